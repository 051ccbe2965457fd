"""Issue 32: how much of a `tipguard tune` study's training the reuse of promoted trials saves.

A trial hyperband promotes to a larger budget now goes on from its smaller budget's run, or
keeps that run's result when early stopping ended it (tools/training/src/tune/objective.rs).
From the stored trials of a study trained before the reuse (whose trial seconds are whole
runs), this counts the epochs and estimates the training seconds the same study spends with
it (the results are the same bits either way).

    python3 scripts/study_reuse.py STUDY.sqlite
"""
import sqlite3
import sys


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    db = sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True)
    cols = [r[1] for r in db.execute("pragma table_info(trials)")]
    rows = [dict(zip(cols, r)) for r in db.execute("select * from trials")]
    done = {(r["iteration"], r["stage"], r["config_id"]): r for r in rows if r["val_loss"] is not None}
    epochs = sum(r["epochs_run"] for r in done.values())
    seconds = sum(r["train_seconds"] for r in done.values())
    saved_epochs = saved_seconds = 0.0
    for (it, stage, config), r in done.items():
        before = done.get((it, stage - 1, config)) if stage > 0 else None
        if before is None:
            continue
        if before["epochs_run"] < before["epochs"]:
            # Early stopping ended the smaller budget: the promoted trial keeps its result.
            saved_epochs += r["epochs_run"]
            saved_seconds += r["train_seconds"]
        else:
            # It goes on from the smaller budget's last epoch: those epochs are not run again.
            saved_epochs += before["epochs_run"]
            saved_seconds += r["train_seconds"] * before["epochs_run"] / max(r["epochs_run"], 1)
    print(f"{len(done)} trials: {epochs} epochs, {seconds:.0f} s of training from the start")
    print(f"with the reuse: {epochs - saved_epochs:.0f} epochs ({100 * saved_epochs / epochs:.1f} % fewer), "
          f"about {seconds - saved_seconds:.0f} s ({100 * saved_seconds / seconds:.1f} % less, "
          f"{seconds / (seconds - saved_seconds):.2f}x)")


if __name__ == "__main__":
    main()
