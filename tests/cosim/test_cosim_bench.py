"""benchmarks/bench_cosim.py in smoke mode: all three masters on both systems, agreeing."""


def test_benchmark_smoke_runs_all_three_masters(built_fmus, capsys):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_cosim.py"
    spec = importlib.util.spec_from_file_location("bench_cosim", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    bench.main(["--stop", "0.02"])
    out = capsys.readouterr().out
    for master in ("co_sim", "libcosim", "fmpy.ssp"):
        rows = [ln for ln in out.splitlines() if ln.split()[:1] == [master] and len(ln.split()) == 6]
        assert len(rows) == 2, master  # a table row for each system
    diffs = [float(line.rsplit("=", 1)[1]) for line in out.splitlines() if line.startswith("libcosim vs co_sim")]
    assert len(diffs) == 2 and max(diffs) < 1e-9
