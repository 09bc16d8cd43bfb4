"""Helpers for the tests that stop and resume training runs (imported by name: not a test module)."""


def run_keeping_snapshot(config, run_dir, snapshot, after_iteration: int = 1):
    """Train ``config`` in ``run_dir`` to its end, copying the run directory to ``snapshot`` as a run killed right
    after iteration ``after_iteration`` would leave it. Returns the trainer."""
    import shutil

    from modbot.train.trainer import Trainer

    trainer = Trainer(config, run_dir, progress=False)
    save_state = trainer.save_state

    def save_and_copy():
        save_state()
        if trainer.iteration == after_iteration and not snapshot.exists():
            shutil.copytree(trainer.run_dir, snapshot)
    trainer.save_state = save_and_copy
    trainer.run()
    return trainer
