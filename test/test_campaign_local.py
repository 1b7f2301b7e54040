"""``antislip campaign`` on its own LocalCluster: Ctrl-C, ``--resume``, ``antislip report`` of a
campaign directory, the one-line refusals, and imports kept lazy."""
from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import timeouts

psutil = pytest.importorskip("psutil")
pytest.importorskip("distributed")

from antislip_ros import cli  # noqa: E402
from antislip_ros.analysis import load_campaign  # noqa: E402
from antislip_ros.campaign import dataset  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
ENV.pop("DASK_SCHEDULER_ADDRESS", None)

pytestmark = pytest.mark.cluster
CHUNKS = 6


def campaign(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "campaign",
                             *map(str, args)], env=ENV, cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def chunk_files(out: Path) -> dict[str, tuple[int, int]]:
    """Chunk file name -> (inode, mtime in ns), of the complete chunks (not of a chunk still
    being written under its temporary name, which the glob matches too)."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in (out / "runs").glob("*.parquet") if not p.name.startswith(dataset.TEMP)}


def test_ctrl_c_then_resume_runs_only_the_missing_chunks(tmp_path):
    out = tmp_path / "c"
    args = ("oil_spot", "--strategies", "root", "--seeds", 20 * CHUNKS, "--chunk", 20,
            "--workers", 1, "--output", out)
    proc = campaign(*args)
    children = []
    try:
        deadline = time.monotonic() + timeouts.RUN
        while not chunk_files(out) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children, "the LocalCluster's worker processes"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=timeouts.EXIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            for child in children:
                with contextlib.suppress(psutil.NoSuchProcess):
                    child.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("antislip: interrupted: ") and "--resume" in last, err
    _, alive = psutil.wait_procs(children, timeout=timeouts.EXIT)
    assert not alive, "worker processes left behind"
    before = chunk_files(out)
    assert 1 <= len(before) < CHUNKS, before
    assert not list((out / "runs").glob(".tmp-*")), "a partial chunk left behind"
    assert dataset.written_keys(out) == {Path(n).stem for n in before}

    again = campaign(*args, "--resume", "--json")
    stdout, err = again.communicate(timeout=timeouts.RUN)
    assert again.returncode == 0, err
    assert f"resume: {len(before)} of {CHUNKS} chunks already in" in err
    after = chunk_files(out)
    assert len(after) == CHUNKS
    assert {n: after[n] for n in before} == before, "a written chunk was run again"
    summary = json.loads(stdout)
    assert summary["runs_this_invocation"] == 20 * (CHUNKS - len(before))
    assert summary["check"]["complete"] and summary["check"]["runs"] == 20 * CHUNKS
    df = load_campaign(out)
    assert list(df.seed) == list(range(1, 20 * CHUNKS + 1))

    # the same directory again: refused without --resume, and for a different campaign
    for extra, text in (((), "already holds a campaign"),
                        (("--resume", "--seeds", "7"), "holds a different campaign")):
        code, err = _main(*args, *extra)
        assert code == 2 and text in err and err.count("\n") == 1, err
    _report_of_the_campaign(out, df, tmp_path)


def _report_of_the_campaign(out, df, tmp_path):
    """``antislip report DIR`` recomputes the summary from the dataset; load_campaign
    round-trips what the campaign wrote."""
    again = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "antislip_ros.cli", "report", str(out),
                           "--output", str(again), "--json"], env=ENV, cwd=REPO, text=True,
                          capture_output=True, timeout=timeouts.COMMAND)
    assert proc.returncode == 0, proc.stderr
    [group] = json.loads(proc.stdout)["groups"]
    assert (group["scenario"], group["strategy"], group["runs"]) == ("oil_spot", "root", len(df))
    assert group["stopping_distance_m"]["mean"] == pytest.approx(df.stopping_distance_m.mean(),
                                                                 rel=1e-12)
    assert group["stopping_distance_m"]["p95"] == pytest.approx(
        df.stopping_distance_m.quantile(0.95), rel=1e-12)
    assert (again / "ecdf_stopping_distance.png").is_file()
    written = json.loads((out / "summary.json").read_text())["groups"]
    assert written == json.loads(proc.stdout)["groups"]


def _main(*args) -> tuple[int, str]:
    """``antislip campaign ARGS`` in this process: its exit code and stderr."""
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["campaign", *map(str, args)])
    return code, err.getvalue()


@pytest.mark.parametrize("args, text", [
    (("oil_spot", "--strategies", "root,bogus"), "--strategies: unknown 'bogus'"),
    (("oil_spot", "--seeds", "0"), "--seeds"),
    (("oil_spot", "--seeds", "a:b"), "--seeds"),
    (("oil_spot", "--chunk", "0"), "--chunk"),
    (("no_such_scenario",), "no such file or shipped scenario"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, args, text):
    code, err = _main(*args, "--output", tmp_path / "c")
    assert code == 2 and err.startswith("antislip: error: ") and err.count("\n") == 1, err
    assert text in err


def test_a_q_outside_its_range_is_a_one_line_error(tmp_path):
    path = tmp_path / "bad_q.yaml"
    path.write_text("control: {strategy: root, q: {nu_0: 0.5}}\n")
    code, err = _main(path, "--strategies", "root", "--output", tmp_path / "c")
    assert code == 2 and err.count("\n") == 1, err
    assert "control.q[root].nu_0" in err and "allowed" in err


def test_an_unwritable_output_is_a_one_line_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, err = _main("oil_spot", "--seeds", "5", "--output", blocker / "c")
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"antislip: error: --output: cannot write to {blocker / 'c'}")


def test_the_cli_and_the_analysis_package_import_no_heavy_dependency():
    code = ("import sys, antislip_ros.cli, antislip_ros.analysis; "
            "print(sorted(m for m in ('dask', 'distributed', 'pandas', 'pyarrow', 'polars', "
            "'tqdm') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], env=ENV, cwd=REPO, text=True,
                         capture_output=True, timeout=timeouts.COMMAND, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("there", [False, True])
def test_resume_of_a_directory_without_a_campaign_is_one_line_and_exit_2(tmp_path, there):
    out = tmp_path / "c"
    if there:
        out.mkdir()
    proc = campaign("oil_spot", "--seeds", "4", "--output", out, "--resume")
    _, err = proc.communicate(timeout=timeouts.COMMAND)
    assert proc.returncode == 2, err[-2000:]
    (line,) = err.splitlines()
    assert line.startswith("antislip: error: --resume: ") and str(out) in line, line
    assert ("holds no campaign" if there else "does not exist") in line
    assert out.exists() == there and (not there or not any(out.iterdir()))
