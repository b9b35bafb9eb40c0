"""The equal tuning's engines (services.experiments.parallel): a seeded study gives the same
trials in process, on a local process pool and on a Dask cluster (a real
distributed.LocalCluster on 127.0.0.1), and the CLI writes the gains file and the curves."""

from __future__ import annotations

import json
from pathlib import Path

from services.cli.experiment import main
from services.experiments.gains_io import read_gains_file
from services.experiments.parallel import dask_cluster, process_pool
from services.experiments.run import load_gains
from tdacm.control.gains import Provenance, full_gains
from tdacm.experiments import scenarios as scn
from tdacm.experiments import tune as tun

SC = scn.tuning_scenario(0.3)
KW = dict(budget=6, scenario=SC, batch=3, n_startup=2)  # trials 3-5 come from TPE's model


def test_the_pool_path_is_seeded_and_reproducible() -> None:
    with process_pool(2) as m:
        a = tun.tune("pd_pi", seed=5, map_fn=m, **KW)  # type: ignore[arg-type]
        b = tun.tune("pd_pi", seed=5, map_fn=m, **KW)  # type: ignore[arg-type]
        c = tun.tune("pd_pi", seed=6, map_fn=m, **KW)  # type: ignore[arg-type]
    serial = tun.tune("pd_pi", seed=5, **KW)  # type: ignore[arg-type]
    assert len(a.history) == 6
    assert a.history == b.history == serial.history
    # trial 0 is the hand-set gains whatever the seed; the sampled ones follow the seed
    assert a.history[0] == c.history[0]
    assert a.history[0][0] == tun.hand_gains("pd_pi", "ideal")
    assert all(ga != gc for (ga, _), (gc, _) in zip(a.history[1:], c.history[1:], strict=True))
    assert a.best_cost == min(a.costs) <= a.default_cost


def test_the_dask_path_gives_the_pool_paths_result() -> None:
    from distributed import LocalCluster

    with LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, memory_limit="1GiB") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        with dask_cluster(cluster.scheduler_address) as m:
            d = tun.tune("pd_pi", seed=5, map_fn=m, **KW)  # type: ignore[arg-type]
    with process_pool(2) as m:
        p = tun.tune("pd_pi", seed=5, map_fn=m, **KW)  # type: ignore[arg-type]
    assert d.history == p.history
    assert d.best_gains == p.best_gains and d.best_cost == p.best_cost


def test_the_cli_tunes_on_the_full_dynamics_and_writes_gains_and_curves(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    assert main(["tune", "--plant", "full", "--budget", "3", "--batch", "3", "--seed", "1",
                 "--workers", "2", "--duration", "0.1", "--laws", "pd_pi,cismc",
                 "--out", str(out)]) == 0
    gains, source = load_gains(out / "tuned_gains.json")
    assert source.endswith("tuned_gains.json") and set(gains) == {"pd_pi", "cismc"}
    # and a gains file per law with its provenance, the same numbers (gains_file loads them)
    assert load_gains(out)[0] == gains
    for name in ("pd_pi", "cismc"):
        f = read_gains_file(out / f"{name}_full.yaml")
        pv = f.provenance
        assert f.plant == "full" and isinstance(pv, Provenance) and pv.trials == 3 and pv.seed == 1
        assert "--plant full --budget 3 --seed 1" in pv.command
        # the k_e_hat it ran with, the shipped file's (its force gains are in its units)
        assert f.k_e_hat is not None and f.k_e_hat == full_gains(name).k_e_hat
    boxes = tun.spaces("full")
    for name, g in gains.items():
        for k, v in g.items():
            lo, hi = boxes[name][k]
            assert lo <= v <= hi
    curves = json.loads((out / "convergence.json").read_text())
    assert curves["plant"] == "full"
    for name in ("pd_pi", "cismc"):
        c = curves["laws"][name]
        assert len(c["cost"]) == 3 and c["best_so_far"] == tun.best_so_far(c["cost"])
        assert c["convergence"] == tun.converged(c["cost"])
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
