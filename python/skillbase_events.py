# SPDX-License-Identifier: Apache-2.0
"""Skill events for skillbase, built by a ROS executor. Standard library only.

A cell tells skillbase which skill ran when by publishing three kinds of JSON event as
``std_msgs/String`` on the ``/skillbase/*`` topics, recorded in the same bag as the signals::

    from skillbase_events import Run, TOPICS

    run = Run("cell-2026-12-21-001", robots=["yk_architect", "yk_destroyer"], design="tower_4")
    publish(TOPICS["run"], run.start(now_ns()))
    inv = run.invocation("Pick", "pick", robots=["yk_architect"], brick="b1", step_index=1)
    publish(TOPICS["invocation_start"], inv.start(now_ns(), pre=[("Reachable(b1)", True, None)]))
    ...  # the skill runs; its signals are recorded as usual
    publish(TOPICS["invocation_end"], inv.end(now_ns(), "success", post=[("Holding(b1)", True, 0.93)]))
    publish(TOPICS["run"], run.end(now_ns(), "success", survival_length=1, steps_total=1, reason="completed"))

``publish(topic, text)`` is yours: with rospy, ``rospy.Publisher(topic, String, queue_size=100,
latch=False).publish(String(data=text))``; with rclpy, a ``String`` publisher per topic. For a
bag recorded without these topics, write the same events to a sidecar file next to it with
:class:`Sidecar` (``cell.bag`` → ``cell.skillbase.jsonl``).

The events are skillbase's log format v1 (``docs/log-format.md``); ``docs/real-cell.md`` is the
guide.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, Tuple

#: The topics, by event kind.
TOPICS = {
    "run": "/skillbase/run",
    "invocation_start": "/skillbase/invocation/start",
    "invocation_end": "/skillbase/invocation/end",
}

#: A condition result: (name, passed, value or None), e.g. ("Holding(b1)", True, 0.93).
Condition = Tuple[str, bool, Optional[float]]

OUTCOMES = ("success", "failure", "aborted")


def _conditions(cs: Iterable[Condition]) -> list:
    return [{"name": n, "passed": bool(p), "value": None if v is None else float(v)} for n, p, v in cs]


def _json(obj: dict) -> str:
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


class Run:
    """One run: its id, metadata, and the invocations it hands out (ids 1, 2, …)."""

    def __init__(self, run_id: str, robots: Sequence[str], **metadata: Any) -> None:
        self.run_id = run_id
        self.metadata = {k: str(v) for k, v in metadata.items()}
        self.metadata["robots"] = ",".join(robots)
        self._next_id = 1

    def start(self, time_ns: int) -> str:
        """The run start event (carries the run metadata)."""
        return _json({"event": "start", "run_id": self.run_id, "time_ns": int(time_ns), "metadata": self.metadata})

    def end(self, time_ns: int, outcome: str, survival_length: int, steps_total: int, reason: str) -> str:
        """The run end event."""
        assert outcome in OUTCOMES, outcome
        return _json({
            "event": "end", "run_id": self.run_id, "time_ns": int(time_ns), "outcome": outcome,
            "survival_length": int(survival_length), "steps_total": int(steps_total), "reason": reason,
        })

    def invocation(self, skill: str, verb: str, robots: Sequence[str], **info: Any) -> "Invocation":
        """A new invocation of `skill` (e.g. "Pick", verb "pick") by `robots`.

        `info` may hold: kind ("atomic" or "meta"), parent_id, step_index, meta_skill, object,
        brick, policy, params (dict), predicted_p_fail, context (dict: layer, attempt, …).
        """
        inv = Invocation(self.run_id, self._next_id, skill, verb, list(robots), info)
        self._next_id += 1
        return inv


class Invocation:
    """One skill invocation; builds its start and end events."""

    _KEYS = ("parent_id", "step_index", "meta_skill", "object", "brick", "policy", "predicted_p_fail")

    def __init__(self, run_id: str, invocation_id: int, skill: str, verb: str, robots: list, info: dict) -> None:
        unknown = set(info) - set(self._KEYS) - {"kind", "params", "context"}
        if unknown:
            raise ValueError(f"unknown invocation fields: {sorted(unknown)}")
        self.invocation_id = invocation_id
        self.info = {"run_id": run_id, "invocation_id": invocation_id, "kind": info.get("kind", "atomic"),
                     "skill": skill, "verb": verb, "robots": robots,
                     "params": info.get("params", {}), "context": info.get("context", {})}
        for k in self._KEYS:
            self.info[k] = info.get(k)
        self.start_ns: Optional[int] = None
        self.pre: list = []

    def start(self, time_ns: int, pre: Iterable[Condition] = ()) -> str:
        """The invocation start event, with its pre-condition results."""
        self.start_ns, self.pre = int(time_ns), _conditions(pre)
        return _json({"start_ns": self.start_ns, **self.info, "pre": self.pre})

    def end(self, time_ns: int, outcome: str, post: Iterable[Condition] = (), failure_mode: Optional[str] = None,
            detected: Optional[bool] = None) -> str:
        """The invocation end event: outcome ("success", "failure", "aborted") and post-conditions."""
        assert outcome in OUTCOMES, outcome
        if self.start_ns is None:
            raise RuntimeError("end() before start()")
        end = int(time_ns)
        return _json({"start_ns": self.start_ns, "end_ns": end, "duration_ns": end - self.start_ns, **self.info,
                      "outcome": outcome, "failure_mode": failure_mode, "detected": detected,
                      "pre": self.pre, "post": _conditions(post)})


class Sidecar:
    """Writes events to `<bag stem>.skillbase.jsonl` next to a recording (one JSON line each)."""

    def __init__(self, recording: str) -> None:
        p = Path(recording)
        self.path = p.with_name(p.name.split(".")[0] + ".skillbase.jsonl")
        self._f = self.path.open("a", encoding="utf-8")

    def write(self, topic: str, time_ns: int, event_json: str) -> None:
        """Appends one event as it would have been published on `topic` at `time_ns`."""
        assert topic in TOPICS.values(), topic
        self._f.write(_json({"topic": topic, "time_ns": int(time_ns), "data": json.loads(event_json)}) + "\n")
        self._f.flush()

    def close(self) -> None:
        """Closes the file."""
        self._f.close()
