"""The rig's results: ``junit.xml`` (one testcase per case and criterion), ``report.md`` and
``report.html`` (every case's table and the plots of its recording).

In the JUnit file each case is a testsuite; its testcase ``run`` is the run itself (completed,
standstill, and without fail-safe, rejected or foreign commands unless the case injects a fault),
then one testcase per criterion, whose failure message says the measured value against the limit.
"""
from __future__ import annotations

import html
import os
from pathlib import Path

from antislip_ros.core import faults as core_faults

from .programme import CRITERIA, number


def _value(x: float, unit: str) -> str:
    return number(x) if unit == "1" else f"{number(x)} {unit}"

RUN = "run"
"""The testcase of the run itself."""


def verdict_line(result) -> str:
    """The case's verdict in one line (the progress line's end)."""
    if result.skipped:
        return f"SKIPPED: {result.skipped}"
    if result.error:
        return f"ERROR: {result.error}"
    why = ([result.clean_failure] if result.clean_failure else []) + list(result.failures.values())
    head = f"{'PASS' if result.passed else 'FAIL'} ({len(result.case.criteria)} criteria, " \
           f"{result.seconds:.0f} s)"
    return head + (": " + "; ".join(why) if why else "")


def rows(result) -> list[tuple]:
    """``(testcase, measured, limit, verdict, message)`` of the run and each criterion."""
    out = []
    if result.skipped:
        out.append((RUN, "", "", "skipped", result.skipped))
    elif result.error:
        out.append((RUN, "", "", "error", result.error))
    else:
        out.append((RUN, "completed", "", "fail" if result.clean_failure else "pass",
                    result.clean_failure or ""))
    for c in result.case.criteria:
        limit = f"{c.bound} {_value(c.limit, c.unit)}"
        if c.name in result.measured:
            measured = _value(result.measured[c.name], c.unit)
            verdict = "fail" if c.name in result.failures else "pass"
            message = result.failures.get(c.name, "")
        else:
            measured, verdict = "", "skipped" if result.skipped else "error"
            message = result.skipped or f"not measured: {result.error}"
        out.append((c.name, measured, limit, verdict, message))
    return out


def write_junit(programme, results, path: Path) -> Path:
    from junitparser import Error, Failure, JUnitXml, Skipped, TestCase, TestSuite

    xml = JUnitXml(programme.name)
    for r in results:
        suite = TestSuite(r.case.name)
        suite.add_property("scenario", r.case.scenario_name)
        if r.case.description:
            suite.add_property("description", r.case.description)
        sources = {c.name: c.source for c in r.case.criteria}
        for name, _measured, _limit, verdict, message in rows(r):
            tc = TestCase(name, f"{programme.path.stem}.{r.case.name}",
                          r.seconds if name == RUN else 0.0)  # the run's time, once
            kind = {"fail": Failure, "error": Error, "skipped": Skipped}.get(verdict)
            if kind is not None:
                result = kind(message, verdict) if kind is not Skipped else kind(message)
                if name in sources:
                    result.text = f"limit: {sources[name]}"
                tc.result = [result]
            suite.add_testcase(tc)
        xml.add_testsuite(suite)
    xml.update_statistics()
    xml.write(str(path), pretty=True)
    return path


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_markdown(programme, results, path: Path, *, unit: str, mode: str) -> Path:
    passed = sum(r.passed for r in results)
    lines = [f"# {programme.name}", "",
             f"Programme `{programme.path}`; unit under test: {unit}; {mode}. "
             f"{passed} of {len(results)} case(s) passed.", "",
             "| case | verdict | time [s] | why |", "|---|---|---|---|"]
    for r in results:
        verdict = ("skipped" if r.skipped else "error" if r.error
                   else "pass" if r.passed else "fail")
        why = r.skipped or r.error or "; ".join(
            ([r.clean_failure] if r.clean_failure else []) + list(r.failures.values()))
        lines.append(f"| {r.case.name} | {verdict} | {r.seconds:.0f} | {_md(why)} |")
    for r in results:
        lines += ["", f"## {r.case.name}", "",
                  f"{_md(r.case.description)} (scenario `{r.case.scenario_name}`"
                  + (", faults: " + ", ".join(_fault_text(f) for f in r.case.faults)
                     if r.case.faults else "") + ")", "",
                  "| criterion | measured | limit | verdict | limit's source |",
                  "|---|---|---|---|---|"]
        sources = {c.name: c.source for c in r.case.criteria}
        for name, measured, limit, verdict, message in rows(r):
            shown = measured if verdict != "error" else message
            lines.append(f"| {name} | {_md(shown)} | {limit} | {verdict} | "
                         f"{_md(sources.get(name, ''))} |")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_html(programme, results, path: Path, *, unit: str, mode: str) -> Path:
    e = html.escape
    parts = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
             f"<title>{e(programme.name)}</title>",
             "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
             "td,th{border:1px solid #999;padding:2px 6px}.fail,.error{color:#b00}"
             ".pass{color:#070}img{max-width:48%;margin:4px}</style></head><body>",
             f"<h1>{e(programme.name)}</h1>",
             f"<p>Unit under test: {e(unit)}; {e(mode)}; "
             f"{sum(r.passed for r in results)} of {len(results)} case(s) passed.</p>"]
    for r in results:
        parts.append(f"<h2 id='{e(r.case.name)}'>{e(r.case.name)}</h2>"
                     f"<p>{e(r.case.description)} (scenario <code>{e(r.case.scenario_name)}"
                     "</code>)</p><table><tr><th>criterion</th><th>measured</th><th>limit</th>"
                     "<th>verdict</th><th>message</th></tr>")
        for name, measured, limit, verdict, message in rows(r):
            what = CRITERIA[name][1] if name in CRITERIA else "the run itself"
            parts.append(f"<tr><td title='{e(what)}'>{e(name)}</td><td>{e(measured)}</td>"
                         f"<td>{e(limit)}</td><td class='{verdict}'>{verdict}</td>"
                         f"<td>{e(message)}</td></tr>")
        parts.append("</table>")
        for png in r.plots:
            rel = os.path.relpath(png, path.parent)
            parts.append(f"<a href='{e(rel)}'><img src='{e(rel)}' alt='{e(png.stem)}'></a>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts) + "\n")
    return path


def write_all(programme, results, out: Path, *, unit: str, mode: str) -> list[Path]:
    """Write the three files into ``out``; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    return [write_junit(programme, results, out / "junit.xml"),
            write_markdown(programme, results, out / "report.md", unit=unit, mode=mode),
            write_html(programme, results, out / "report.html", unit=unit, mode=mode)]


def _fault_text(fault) -> str:
    """``stuck_valve axle 1 from x = 21 m``, ``state_delay axle 4 from x = 10 m (periods 5)``:
    a case's fault as the report names it."""
    onset = f" from {core_faults.onset_text(dict(fault.onset))}" if fault.onset else ""
    settings = ", ".join(f"{k} {v:g}" for k, v in fault.settings)
    return f"{fault.kind} axle {fault.axle}{onset}" + (f" ({settings})" if settings else "")
