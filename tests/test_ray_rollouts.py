"""Episodes in Ray actors give the figures the process pool gives: evaluation, Table 1 and a trainer's data.

The process-pool side runs on one worker (in this process): that the pool's figures do not depend on its number of
workers is tested in test_sim.py. Starting actors costs seconds (each imports torch), and an actor holds its CPU
while it lives, so each test closes its pool before the next starts one.
"""

import json

import numpy as np

from modbot.cli import main
from modbot.compare import compare
from modbot.control.parallel import EpisodeJob, WorkerPool
from modbot.control.ray_pool import RayPool
from modbot.design.design import Design
from modbot.evaluate import evaluate
from modbot.train.config import load_config
from modbot.train.trainer import Trainer


def test_evaluation_and_table1_on_ray_equal_the_process_pool_and_keep_job_order(ray_cluster):
    designs = [Design.from_string("lwllwl")]
    kwargs = {"episodes": 2, "steps": 16, "seed": 3, "progress": False}
    table_args = ([Design.from_string("lwllwl")], [Design.from_string("wlllwl")], ["flat"], ["curbs"], [2.0])
    jobs = [EpisodeJob(design="lwllwl", terrain="flat", height_cm=0, controller="tripod", seed=s, steps=6 + s)
            for s in range(5)]
    with RayPool(ray_cluster, workers=2) as pool:
        pool_rows = evaluate("tripod", designs, ["curbs"], [2.0], workers=1, **kwargs)
        ray_rows = evaluate("tripod", designs, ["curbs"], [2.0], pool=pool, **kwargs)
        assert ray_rows == pool_rows and len(set(pool_rows[0]["distances"])) == 2  # two distinct starts

        by_pool = compare("zero", "tripod", *table_args, episodes=1, steps=12, workers=1, progress=False)
        by_ray = compare("zero", "tripod", *table_args, episodes=1, steps=12, progress=False, pool=pool)
        assert by_ray == by_pool and by_pool["table"][0]["baseline"] > 0

        assert [t.steps for t in pool.run(jobs, progress=False)] == [6, 7, 8, 9, 10]


def test_compare_with_ray_on_the_command_line_writes_the_pools_table(ray_cluster, tmp_path):
    args = ["compare", "--controller", "zero", "--seen-design", "lwllwl", "--unseen-design", "wlllwl",
            "--seen-terrain", "flat", "--unseen-terrain", "curbs", "--height-cm", "2", "--episodes", "1",
            "--steps", "8", "--quiet"]
    assert main([*args, "--workers", "1", "--out", str(tmp_path / "pool.json")]) == 0
    assert main([*args, "--ray", ray_cluster, "--out", str(tmp_path / "ray.json")]) == 0
    assert json.loads((tmp_path / "ray.json").read_text()) == json.loads((tmp_path / "pool.json").read_text())


def test_a_trainers_random_data_on_ray_equals_the_process_pool(ray_cluster, tmp_path):
    config = load_config("learn-check", {"workers": 1, "data": {"initial_episodes": 3, "initial_steps": 12}})
    data = {}
    for name, ray in (("pool", None), ("ray", ray_cluster)):
        trainer = Trainer(config, tmp_path / name, progress=False, ray=ray)
        trainer.collect_initial()
        assert isinstance(trainer._pool, RayPool if ray else WorkerPool)
        trainer._pool.close()
        data[name] = trainer.data["lwllwl"]
    assert len(data["ray"]) == len(data["pool"]) == 1
    for field in ("states", "actions", "heightmaps"):
        np.testing.assert_array_equal(getattr(data["ray"][0], field), getattr(data["pool"][0], field))
