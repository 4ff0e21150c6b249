"""An interrupted bench loses nothing it measured: each phase is saved as it ends, and a
bench of the same identity resumes after the last saved phase.

The measurements are replaced by stand-ins that count their calls and return numbers made
from their arguments (the bench's own sequencing, saving and resuming run as they are):
the subject is what is measured again after an interruption, not the figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import rmpbench.bench as bench
from rmpbench.cli import main
from rmpbench.report.bench import render_bench

BENCH = Path(__file__).resolve().parent.parent / "reports" / "reference" / "bench" / "bench.json"
#: the measuring functions that run_bench calls, replaced here
MEASURES = ("bench_stream", "bench_loop", "fixed_cost", "abi_overhead", "ns_per_iteration")
MEASURES += ("batch_rate", "bench_front", "bench_scaling", "bench_jit")


class Interrupt(Exception):
    """Stands for the Ctrl-C or kill that ends a bench."""


class Calls:
    """The stand-ins' call counts, and the one (``stop_at``) to raise Interrupt instead."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.stop_at: str | None = None

    def stand_in(self, name: str):
        def measure(*args, **kwargs):
            if self.stop_at == name:
                self.stop_at = None
                raise Interrupt(name)
            self.counts[name] = self.counts.get(name, 0) + 1
            if name == "bench_scaling":  # fit_exponents reads these rows
                return [{"solver": "E47", "n": n, "us_per_step": 1.5 * n} for n in (4, 8)]
            row = {"measure": name, "call": self.counts[name], "args": [str(a) for a in args]}
            if name == "bench_stream":  # the loops' phase reads which solvers were capped
                row.update(solver=args[1], tier=kwargs["tier"], capped=False)
            return row

        return measure


@pytest.fixture
def calls(monkeypatch) -> Calls:
    """Each measuring function of rmpbench.bench replaced by one that counts its calls and
    returns a JSON-ready value of its name, call number and arguments."""
    calls = Calls()
    for name in MEASURES:
        monkeypatch.setattr(bench, name, calls.stand_in(name))
    monkeypatch.setattr(bench, "subproblems", lambda sc: list(range(sc.steps)))
    return calls


def _quiet(message: str) -> None:
    pass


def _measured(result: dict) -> dict:
    """The figures of a result (not the environment, which holds the date)."""
    return {k: v for k, v in result.items() if k not in ("environment", "kept_phases")}


def test_a_bench_interrupted_mid_way_resumes_after_its_last_saved_phase(calls):
    whole = bench.run_bench(quick=True, progress=_quiet)
    per_phase, calls.counts = calls.counts, {}
    saved: list[str] = []

    def save(result: dict) -> None:
        saved.append(json.dumps(result, default=float))  # as the command writes it

    calls.stop_at = "ns_per_iteration"
    with pytest.raises(Interrupt):
        bench.run_bench(quick=True, progress=_quiet, save=save)
    kept = json.loads(saved[-1])
    done = ["stream_rows", "loop_rows", "fixed_cost_ns", "abi"]
    assert [k for k in done if k in kept] == done and "ns_per_iteration" not in kept
    before, calls.counts = calls.counts, {}
    assert before == {k: per_phase[k] for k in before}  # the phases up to the interrupt
    said: list[str] = []
    resumed = bench.run_bench(quick=True, progress=said.append, kept=kept)
    # nothing measured twice: the resumed bench measures only what the first did not
    assert calls.counts == {k: v for k, v in per_phase.items() if k not in before}
    assert resumed["kept_phases"] == done
    assert [m for m in said if "kept from the interrupted bench" in m] == [
        f"{k}: kept from the interrupted bench" for k in done
    ]
    # the figures of the two halves are those of the uninterrupted bench
    assert json.loads(json.dumps(_measured(resumed), default=float)) == json.loads(
        json.dumps(_measured(whole), default=float)
    )


def test_a_saved_bench_of_other_sources_is_measured_afresh(calls):
    saved: list[dict] = []
    bench.run_bench(quick=True, progress=_quiet, save=saved.append)
    first, calls.counts = calls.counts, {}
    kept = json.loads(json.dumps(saved[-1], default=float))
    kept["identity"]["sources"] = "0" * 16  # an edit of the package since
    said: list[str] = []
    result = bench.run_bench(quick=True, progress=said.append, kept=kept)
    assert calls.counts == first and result["kept_phases"] == []
    assert any("measured afresh" in m for m in said)


def test_the_command_saves_each_phase_and_a_second_run_finishes_the_bench(
    calls, tmp_path, monkeypatch
):
    out = tmp_path / "bench"
    reference = json.loads(BENCH.read_text())
    calls.stop_at = "bench_front"
    with pytest.raises(Interrupt):
        main(["bench", "--quick", "--out", str(out)])
    partial = json.loads((out / "bench.partial.json").read_text())
    assert "batch" in partial and "front_rows" not in partial
    assert not (out / "bench.json").exists()

    def finish(*, quick, progress, kept, save):  # the rest, with the figures of a real bench
        assert kept == partial and quick
        return dict(reference, kept_phases=["stream_rows", "loop_rows"])

    monkeypatch.setattr(bench, "run_bench", finish)
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    assert not (out / "bench.partial.json").exists()
    assert json.loads((out / "bench.json").read_text())["loop_rows"] == reference["loop_rows"]
    text = (out / "bench.md").read_text()
    assert "Resumed: `stream_rows`, `loop_rows` come from the interrupted bench" in text
    assert "Resumed" not in render_bench(reference)
