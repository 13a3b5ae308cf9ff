"""``twin train-predictor``: generate FMU-labelled scenes, train ``cnn-v1``, write weights and a report."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import typer

DEFAULT_SAMPLES = 96000
DEFAULT_EPOCHS = 20
DEFAULT_THREADS = 1


def register(app: typer.Typer) -> None:
    @app.command("train-predictor")
    def train_predictor(
        samples: int = typer.Option(DEFAULT_SAMPLES, "--samples", help="Scenes to generate (70/15/15 split)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the scenes, the FMU and the training."),
        out: Path = typer.Option(None, "--out", help="Weights file (.pt); default the shipped cnn_v1.pt. "
                                 "The report (.json, .md, _confusion.png) is written next to it."),
        epochs: int = typer.Option(DEFAULT_EPOCHS, "--epochs", help="Training epochs."),
        fmu: Path = typer.Option(None, "--fmu", help="Human-motion FMU (default fmus/build/human_motion.fmu)."),
        threads: int = typer.Option(DEFAULT_THREADS, "--threads", help="CPU threads for training. The default, 1, "
                                    "gives bit-identical weights run to run; the small CNN gains little from more."),
    ) -> None:
        """Train the CNN human-behaviour predictor (000 Sec. III-B) on the human FMU's stand-by moves."""
        from twin.core.options import seed as check_seed
        from twin.errors import fail

        check_seed(seed)
        if samples < 200:
            fail(f"--samples: must be >= 200, got {samples}")
        if epochs < 1:
            fail(f"--epochs: must be >= 1, got {epochs}")
        if threads < 1:
            fail(f"--threads: must be >= 1, got {threads}")
        from planner.predictor.cnn import SHIPPED

        out = out or SHIPPED
        if out.suffix != ".pt":
            fail(f"--out: {out}: expected a .pt file")
        if fmu is None:
            from twin.core.components.human import HumanFMUError, fmu_path

            try:
                fmu = fmu_path()
            except HumanFMUError as exc:
                fail(f"--fmu: {exc}")
        if not fmu.is_file():
            fail(f"--fmu: {fmu}: human-motion FMU not found (build it with `twin fmu build`)")
        report = run_training(samples=samples, seed=seed, out=out, epochs=epochs, fmu=fmu, threads=threads)
        typer.echo(f"cnn-v1 test accuracy {report['test_accuracy']:.3f} (rule-v1 {report['rule_v1_test_accuracy']:.3f}, "
                   f"FMU intended-sector ceiling {report['noise_ceiling']:.3f}); weights {out}")


def reproduce_command(samples: int, seed: int, epochs: int, out: Path, threads: int = DEFAULT_THREADS) -> str:
    cmd = "twin train-predictor"
    if samples != DEFAULT_SAMPLES:
        cmd += f" --samples {samples}"
    if seed != 0:
        cmd += f" --seed {seed}"
    if epochs != DEFAULT_EPOCHS:
        cmd += f" --epochs {epochs}"
    if threads != DEFAULT_THREADS:
        cmd += f" --threads {threads}"
    from planner.predictor.cnn import SHIPPED

    if out.resolve() != SHIPPED.resolve():
        cmd += f" --out {out}"
    return cmd


def inference_ms(model, images, repeats: int = 200) -> float:
    """Median wall time of one single-image forward pass on one CPU thread (benchmark, not a test)."""
    import numpy as np
    import torch

    from planner.predictor.cnn import to_tensor

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        times = []
        with torch.inference_mode():
            for i in range(repeats):
                x = to_tensor(images[i % len(images)][None])
                t0 = time.perf_counter()
                model(x)
                times.append(time.perf_counter() - t0)
        return float(np.median(times) * 1e3)
    finally:
        torch.set_num_threads(old)


def run_training(samples: int, seed: int, out: Path, epochs: int, fmu: Path,
                 threads: int = DEFAULT_THREADS) -> dict[str, Any]:
    """Generate, train, score and write ``out`` plus ``<stem>.json``, ``<stem>.md``, ``<stem>_confusion.png``."""
    import numpy as np
    import torch
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from planner.predictor.base import COMFORT_DISTANCE, STANDBY_DISTANCE
    from planner.predictor.cnn import IMAGE_LAYOUT, DirectionCNN, save_checkpoint
    from planner.predictor.train import confusion, predict_labels, train
    from twin.apps.predictor_data import generate

    t_start = time.perf_counter()
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[info]}"))
    with Progress(*columns) as bar:
        gen = bar.add_task("scenes (human FMU)", total=samples, info="")
        data = generate(samples, seed, fmu, progress=lambda i: bar.update(gen, completed=i) if i % 500 == 0 or
                        i == samples else None)
        t_gen = time.perf_counter() - t_start
        fit = bar.add_task("training", total=epochs, info="")

        def on_epoch(epoch: int, row: dict[str, float]) -> None:
            bar.update(fit, completed=epoch, info=f"loss {row['loss']:.3f}  val {row['val_acc']:.3f}")
            bar.console.print(f"epoch {epoch}: loss {row['loss']:.4f}  validation accuracy {row['val_acc']:.4f}")

        old_threads = torch.get_num_threads()
        torch.set_num_threads(threads)  # fixed, so the reductions (and the weights) repeat run to run
        try:
            result = train(data.images, data.labels, seed=seed, epochs=epochs, progress=on_epoch)
        finally:
            torch.set_num_threads(old_threads)
    t_total = time.perf_counter() - t_start
    model = result.model
    te = result.split.test
    pred = predict_labels(model, data.images[te])
    truth = data.labels[te]
    cm = confusion(truth, pred)
    test_acc = float((pred == truth).mean())
    rule_acc = float((data.rule_labels[te] == truth).mean())
    ceiling = float((data.intended[te] == truth).mean())
    val_acc = max(r["val_acc"] for r in result.history)
    meta = {"image": IMAGE_LAYOUT, "size": int(data.images.shape[1]), "width": 8, "half_width": 0.32, "standby_distance": STANDBY_DISTANCE,
            "comfort_distance": COMFORT_DISTANCE, "seed": seed, "samples": samples, "epochs": epochs,
            "test_accuracy": test_acc}
    assert isinstance(model, DirectionCNN)
    save_checkpoint(out, model, meta)
    report = {
        "predictor": "cnn-v1",
        "command": reproduce_command(samples, seed, epochs, out, threads),
        "threads": threads,
        "samples": samples, "seed": seed, "epochs": epochs, "best_epoch": result.best_epoch,
        "split": {"train": len(result.split.train), "val": len(result.split.val), "test": len(te)},
        "test_accuracy": test_acc,
        "val_accuracy": val_acc,
        "rule_v1_test_accuracy": rule_acc,
        "noise_ceiling": ceiling,
        # No predictor can beat the FMU's own intended sector, so this is the most any can gain over rule-v1.
        "max_points_above_rule_v1": round(100 * (ceiling - rule_acc), 2),
        "offscript_rate": float(data.offscript.mean()),
        "paper_test_accuracy": 0.784,
        "confusion_matrix": cm.tolist(),
        "inference_ms_per_image": inference_ms(model, data.images[te][:64]),
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "weights_bytes": out.stat().st_size,
        "time_s": {"generate": round(t_gen, 1), "total": round(t_total, 1)},
        "torch": torch.__version__,
        "history": result.history,
        "label_counts": np.bincount(data.labels, minlength=8).tolist(),
    }
    stem = out.with_suffix("")
    Path(f"{stem}.json").write_text(json.dumps(report, indent=2) + "\n")
    _confusion_png(cm, Path(f"{stem}_confusion.png"), test_acc, rule_acc)
    Path(f"{stem}.md").write_text(_markdown(report, Path(f"{stem}_confusion.png").name))
    return report


def _confusion_png(cm, path: Path, acc: float, rule_acc: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.4), dpi=100)
    im = ax.imshow(cm, cmap="Blues")
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, str(cm[i, j]), ha="center", va="center", fontsize=7,
                    color="white" if cm[i, j] > cm.max() / 2 else "black")
    labels = [f"{k * 45}" for k in range(8)]
    ax.set_xticks(range(8), labels)
    ax.set_yticks(range(8), labels)
    ax.set_xlabel("predicted sector (deg from +x)")
    ax.set_ylabel("FMU stand-by sector")
    ax.set_title(f"cnn-v1 test: {acc:.1%} (rule-v1 {rule_acc:.1%})")
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _markdown(r: dict[str, Any], png: str) -> str:
    return f"""# cnn-v1 training report

Reproduce: `{r['command']}`

| | |
|---|---|
| scenes (human FMU) | {r['samples']} (train {r['split']['train']} / val {r['split']['val']} / test {r['split']['test']}) |
| epochs (best) | {r['epochs']} ({r['best_epoch']}) |
| **cnn-v1 test accuracy** | **{r['test_accuracy']:.1%}** |
| rule-v1, same test set | {r['rule_v1_test_accuracy']:.1%} |
| FMU's own intended sector (noise ceiling) | {r['noise_ceiling']:.1%} |
| cnn-v1 above rule-v1 (most possible: ceiling - rule-v1) | {100 * (r['test_accuracy'] - r['rule_v1_test_accuracy']):.1f} points ({r['max_points_above_rule_v1']:.1f}) |
| off-script stand-by moves | {r['offscript_rate']:.1%} |
| 000's reported test accuracy | 78.4 % (10 584 images) |
| inference, one image, 1 thread | {r['inference_ms_per_image']:.3f} ms |
| parameters / weights file | {r['parameters']} / {r['weights_bytes']} bytes |
| time (generate / total) | {r['time_s']['generate']} s / {r['time_s']['total']} s |

![confusion matrix]({png})
"""
