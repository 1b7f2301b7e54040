"""The plant's end-of-run report: the JSON of /run/end (contract.END_OF_RUN) and report_file."""
from __future__ import annotations

from msg_defs.convert import NS_PER_S, strict_json


def end_report(reason: str, steps: int, t_s: float, kpi: dict | None, gate, p_h, timing: dict,
               stalls: dict, published: dict, received: dict, *, run_id: str = "",
               foreign: dict | None = None, conflict: str | None = None,
               realtime: dict | None = None, recorder_match: dict | None = None,
               joined: dict | None = None, faults: list | None = None) -> dict:
    """Why and when the run ended, its KPIs, what the command gate saw, the steps without
    their p_h (``p_h``: :class:`.plant_inputs.DistributorPressures`), timing, the plant's own
    stalls (:meth:`.pacing.Lockstep.stall_report`) and counts (``received``: of the bound
    publishers; ``foreign``: of any other, per topic), the conflict that kept an aborted run from
    starting, the plant's real-time scheduling and the command topics whose recording rests on
    the recorder's side of the match (``recorder_match``), and what came to share the plant's
    topics during the run (``joined``: text -> simulated time first seen), and the faults the
    plant injected (``faults``: kind, axle, onset, :meth:`core.faults.Faults.report`)."""
    first = p_h.first_missing_ns
    return {"run_id": run_id, "reason": reason, "steps": steps, "t_s": t_s, "kpi": kpi,
            "rejected": gate.rejected, "failsafe_events": gate.events,
            "distributor_pressure_missing": p_h.missing,
            "distributor_pressure_first_missing_t_s": None if first is None else first / NS_PER_S,
            "distributor_pressure_deadline": p_h.deadline, "plant_stalls": stalls,
            "timing": timing,
            "published": published, "received": received, "foreign": foreign or {},
            "conflict": conflict, "realtime": realtime or {},
            "recorder_match": recorder_match or {},
            "joined": [{"t_s": t, "publishers": text} for text, t in (joined or {}).items()],
            "faults": faults or []}


def report_json(report: dict) -> str:
    """``report`` as strict JSON (:func:`msg_defs.convert.strict_json`)."""
    return strict_json(report)


def summary_line(report: dict) -> str | None:
    """The log line of a completed run, None for an aborted one."""
    kpi = report["kpi"]
    if kpi is None:
        return None
    return (f"{report['reason']} after {report['steps']} steps: stopping distance "
            f"{kpi['stopping_distance_m']:.3f} m, braking time {kpi['braking_time_s']:.2f} s; "
            f"{report['timing']['ms_per_step']:.3f} ms per step")
