"""The paper's figures (``spvtp-bench plot KIND``), drawn with matplotlib (the ``[plots]`` extra, imported lazily).

Each ``*_figure`` function takes plain arrays and returns a ``matplotlib.figure.Figure`` (no pyplot, no global
backend state); the ``load_*`` helpers gather those arrays from a ground-truth bundle, predictions files and,
for pictures, a data root. ``save_figure`` writes the same figure as PNG and PDF with no timestamps, so the
same inputs give the same bytes.

Stitching (the full-trajectory figure): every predicted chunk is relative to the EE pose at its current step
t, so it is composed with the *ground-truth* pose at t (``stitch_chunks``: ``p_world = R_t dp + p_t``); errors
therefore never accumulate from one chunk to the next. Step s of the stitched curve comes from the latest
chunk that covers it (the largest t < s with s <= t + H).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.phase_scoring import HORIZON_METRICS
from ..errors import ConfigError, SubmissionError
from ..io import atomic_path, ensure_dir, refuse_protected_output
from ..types import FloatArray, IntArray
from ..values import quote
from ..wording import metric_label

if TYPE_CHECKING:
    from ..data.episodes import Episode
    from ..submission import GroundTruth, Predictions

#: bump when a figure's content changes (the leaderboard caches figures by it)
PLOTS_VERSION = 1
#: the panel titles of the horizon figure, in ``analysis.phase_scoring.HORIZON_METRICS`` order
HORIZON_LABELS = tuple(metric_label(k) for k in HORIZON_METRICS)
#: the x label of the interventions figure
FDE_CHANGE_LABEL = f"Δ{metric_label('fde_cm')}"
STITCH_NOTE = "each chunk composed with the ground-truth pose at its t (no drift accumulates)"
KINDS = ("episode", "chunk", "horizon", "interventions", "phases", "prompts")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f", "#17becf")
_PHASE_COLORS = ("#e8f1fb", "#fdf0dc", "#fbe3e3", "#e6f4e6", "#efe8f7")


def available() -> bool:
    """Whether matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _require() -> None:
    if not available():
        raise ConfigError("figures need matplotlib, which is not installed",
                          fix='install the plots extra: pip install "spvtp-bench[plots]"')


def matplotlib_version() -> str:
    import matplotlib

    return str(matplotlib.__version__)


def new_figure(width_in: float, height_in: float, layout: Any = "constrained") -> Any:
    """A Figure on its own Agg canvas (pyplot's global state is never touched)."""
    _require()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Any, path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` as PNG atomically, without the software stamp (same figure, same bytes)."""
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})
    return Path(path)


def save_figure(fig: Any, out_dir: str | Path, stem: str, dpi: int = 100) -> list[Path]:
    """Write ``OUT/<stem>.png`` and ``OUT/<stem>.pdf`` (the same figure), without timestamps.

    Raises:
        OutputError: ``out_dir`` lies in a ground-truth bundle or a data root.
    """
    refuse_protected_output(out_dir, "figures")
    d = ensure_dir(out_dir)
    png = save_png(fig, d / f"{stem}.png", dpi)
    pdf = d / f"{stem}.pdf"
    with atomic_path(pdf, suffix=".pdf") as tmp:
        fig.savefig(tmp, format="pdf", metadata={"CreationDate": None, "Creator": None, "Producer": None})
    return [png, pdf]


def close(fig: Any) -> None:
    """Release a figure's memory (figures made here are not registered with pyplot)."""
    fig.clear()


# ----------------------------------------------------------------------------------------------------------
# geometry of the figures


def stitch_chunks(positions_m: FloatArray, rotations: FloatArray, t: IntArray, chunks: FloatArray) -> FloatArray:
    """World positions of predicted chunks, each composed with the ground-truth pose at its current step.

    Args:
        positions_m: (M, 3) ground-truth EE positions of the episode's strided steps (world, meters).
        rotations: (M, 3, 3) ground-truth EE rotations.
        t: (n,) current step of each chunk.
        chunks: (n, H, 10) relative actions ``[dp (m), rot6d, g]`` (``T_t^{-1} T_{t+h}``).

    Returns:
        (n, H, 3) ``R_t dp + p_t``: where each chunk puts the EE at t + 1 .. t + H.
    """
    t = np.asarray(t, dtype=np.int64)
    R = np.asarray(rotations, dtype=np.float64)[t]
    p = np.asarray(positions_m, dtype=np.float64)[t]
    dp = np.asarray(chunks, dtype=np.float64)[..., :3]
    return np.einsum("nij,nhj->nhi", R, dp) + p[:, None, :]


def stitch_episode(positions_m: FloatArray, rotations: FloatArray, t: IntArray,
                   chunks: FloatArray) -> tuple[IntArray, FloatArray]:
    """One stitched trajectory from an episode's chunks: step s comes from the latest chunk covering it.

    Args: as ``stitch_chunks``; ``t`` need not be sorted.

    Returns:
        steps (K,) from min(t) + 1 to max(t) + H, and (K, 3) stitched world positions (NaN where no chunk covers
        a step, i.e. a gap longer than H between consecutive chunks).
    """
    t = np.asarray(t, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    world = stitch_chunks(positions_m, rotations, ts, np.asarray(chunks)[order])
    H = world.shape[1]
    steps = np.arange(ts[0] + 1, ts[-1] + H + 1)
    k = np.searchsorted(ts, steps, side="left") - 1  # latest chunk with t < s
    h = steps - ts[k]
    ok = (k >= 0) & (h >= 1) & (h <= H)
    out = np.full((len(steps), 3), np.nan)
    out[ok] = world[k[ok], h[ok] - 1]
    return steps, out


def relative_positions_cm(chunk: FloatArray) -> FloatArray:
    """(H, 3) translations of one (H, 10) chunk in the current EE frame, in cm."""
    return np.asarray(chunk, dtype=np.float64)[:, :3] * 100.0


# ----------------------------------------------------------------------------------------------------------
# the figures


def _show_image(ax: Any, img: np.ndarray | None, title: str) -> None:
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    if img is None:
        ax.text(0.5, 0.5, "not available\n(pass --data-root)", ha="center", va="center", transform=ax.transAxes,
                fontsize=8, color="#666666")
    else:
        ax.imshow(img)


def episode_figure(key: str, gt_positions_m: FloatArray, steps: IntArray, stitched_m: FloatArray,
                   first_frame: np.ndarray | None = None, model: str = "", seed: Any = None) -> Any:
    """The full-trajectory figure: first frame with prompts, stitched prediction vs ground truth in 3D, and the
    per-step position error.

    Args:
        gt_positions_m: (M, 3) ground-truth EE positions of every strided step.
        steps, stitched_m: ``stitch_episode`` output, (K,) and (K, 3).
        first_frame: (h, w, 3) uint8 first frame with the prompt boxes drawn, or None.
    """
    fig = new_figure(12.0, 4.0)
    gs = fig.add_gridspec(1, 3, width_ratios=[1.0, 1.2, 1.3])
    _show_image(fig.add_subplot(gs[0, 0]), first_frame, "first frame + prompts")
    ax3 = fig.add_subplot(gs[0, 1], projection="3d")
    g = np.asarray(gt_positions_m, dtype=np.float64) * 100.0
    s = np.asarray(stitched_m, dtype=np.float64) * 100.0
    ax3.plot(g[:, 0], g[:, 1], g[:, 2], color="#222222", lw=1.5, label="ground truth")
    ax3.plot(s[:, 0], s[:, 1], s[:, 2], color=_COLORS[1], lw=1.2, label="prediction (stitched)")
    ax3.set_xlabel("x (cm)", fontsize=8)
    ax3.set_ylabel("y (cm)", fontsize=8)
    ax3.set_zlabel("z (cm)", fontsize=8)
    ax3.tick_params(labelsize=7)
    ax3.set_title("EE trajectory (world)", fontsize=9)
    ax3.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(gs[0, 2])
    err = np.linalg.norm(s - g[np.asarray(steps)], axis=1)
    ax.plot(steps, err, color=_COLORS[1], lw=1.2)
    ax.set_xlabel("strided step", fontsize=8)
    ax.set_ylabel("position error (cm)", fontsize=8)
    ax.set_title("per-step position error", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    who = f"{model}" + (f", seed {seed}" if seed is not None else "")
    fig.suptitle(f"{key}  {who}\nstitched: {STITCH_NOTE}", fontsize=9)
    return fig


def chunk_figure(sample_id: str, first_frame: np.ndarray | None, current_frame: np.ndarray | None,
                 pred: FloatArray, target: FloatArray, model: str = "") -> Any:
    """The first-chunk figure: first frame with prompts, current frame, predicted vs ground-truth chunk (current
    EE frame, cm), and per-step position (cm), rotation (deg) and gripper (mm) errors.

    Args:
        pred, target: (H, 10) predicted and ground-truth chunks.
    """
    from ..metrics.core import per_sample_errors

    err = per_sample_errors(np.asarray(pred)[None], np.asarray(target)[None])
    fig = new_figure(13.0, 4.2)
    gs = fig.add_gridspec(3, 4, width_ratios=[1.0, 1.0, 1.3, 1.2])
    _show_image(fig.add_subplot(gs[:, 0]), first_frame, "first frame + prompts")
    _show_image(fig.add_subplot(gs[:, 1]), current_frame, "current frame")
    ax3 = fig.add_subplot(gs[:, 2], projection="3d")
    p, g = relative_positions_cm(pred), relative_positions_cm(target)
    ax3.plot(g[:, 0], g[:, 1], g[:, 2], "-o", color="#222222", ms=2, lw=1.2, label="ground truth")
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], "-o", color=_COLORS[1], ms=2, lw=1.2, label="prediction")
    ax3.set_title("chunk in the current EE frame (cm)", fontsize=9)
    ax3.tick_params(labelsize=7)
    ax3.legend(fontsize=7, loc="upper left")
    H = len(p)
    h = np.arange(1, H + 1)
    for row, (key, scale, label) in enumerate((("pos_err_m", 100.0, "position (cm)"), ("rot_err_deg", 1.0, "rotation (deg)"),
                                               ("grip_err_m", 1000.0, "gripper (mm)"))):
        ax = fig.add_subplot(gs[row, 3])
        ax.plot(h, err[key][0] * scale, "-o", ms=2, color=_COLORS[row], lw=1.0)
        ax.set_ylabel(label, fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if row == 2:
            ax.set_xlabel("future step h", fontsize=8)
        if row == 0:
            ax.set_title("per-step error", fontsize=9)
    fig.suptitle(f"{sample_id}  {model}", fontsize=9)
    return fig


def horizon_figure(curves: dict[str, FloatArray]) -> Any:
    """Error against future step h (Pos.L2 cm, Rot.geo deg, Grip.L1 mm), one line per model.

    Args:
        curves: model label -> (H, 3) per-step errors in ``HORIZON_LABELS`` order.
    """
    if not curves:
        raise ConfigError("no models to plot", fix="pass at least one predictions file or folder")
    fig = new_figure(11.0, 3.2)
    axes = [fig.add_subplot(1, 3, j + 1) for j in range(3)]
    for i, (label, c) in enumerate(curves.items()):
        c = np.asarray(c, dtype=np.float64)
        h = np.arange(1, len(c) + 1)
        for j, ax in enumerate(axes):
            ax.plot(h, c[:, j], "-o", ms=2.5, lw=1.2, color=_COLORS[i % len(_COLORS)], label=label)
    for j, ax in enumerate(axes):
        ax.set_title(HORIZON_LABELS[j], fontsize=9)
        ax.set_xlabel("future step h", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    # one legend below the three panels, never over a curve
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=7, frameon=False)
    return fig


def interventions_figure(effects: dict[str, dict[str, dict[str, Any]]], metric_label: str = FDE_CHANGE_LABEL) -> Any:
    """FDE change per prompt condition against the correct prompt, with 95% paired bootstrap intervals.

    Args:
        effects: model label -> condition -> ``{"delta", "ci_low", "ci_high"}`` (``reporting.ranking.condition_effects``).
    """
    conds: list[str] = []
    for per in effects.values():
        conds += [c for c in per if c not in conds]
    if not conds:
        raise ConfigError("no prompt conditions besides 'correct' to plot",
                          fix="pass predictions with intervention conditions (spvtp-bench interventions)")
    fig = new_figure(7.5, 0.9 + 0.32 * len(conds) * max(1, len(effects)) ** 0.5)
    ax = fig.add_subplot(1, 1, 1)
    n = len(effects)
    y = np.arange(len(conds), dtype=np.float64)
    for i, (label, per) in enumerate(effects.items()):
        off = (i - (n - 1) / 2) * (0.7 / max(n, 1))
        rows = [(k, per[c]) for k, c in enumerate(conds) if c in per]
        d = np.array([r["delta"] for _, r in rows])
        lo = np.array([r["ci_low"] for _, r in rows])
        hi = np.array([r["ci_high"] for _, r in rows])
        yy = y[[k for k, _ in rows]] + off
        ax.errorbar(d, yy, xerr=np.stack([d - lo, hi - d]), fmt="o", ms=4, capsize=2, lw=1,
                    color=_COLORS[i % len(_COLORS)], label=label)
    ax.axvline(0.0, color="#444444", lw=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels(conds, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(f"{metric_label} against the correct prompt (95% paired bootstrap)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7)
    return fig


def phases_figure(key: str, gripper_m: FloatArray, speed_m: FloatArray, boundaries: Sequence[int],
                  contacts: dict[str, int], openness: FloatArray | None = None, path: str = "",
                  truth: dict[str, int] | None = None) -> Any:
    """The segmentation diagnostic: gripper openness (or width) and EE speed over the episode's steps, the
    detected phases shaded, the contacts marked, and the synthetic truth (dashed) when known.

    Args:
        gripper_m, speed_m: (M,) gripper width (m) and EE speed (m per strided step).
        boundaries: the four five-phase boundaries (strided steps).
        contacts: ``pick``, ``apex``, ``place`` steps.
        openness: (M,) calibrated openness q, drawn instead of the width when given.
        truth: true boundary / contact steps (``synth_truth.json`` ``phase_steps``), or None.
    """
    from ..analysis.five_phase import PHASE_LABELS

    M = len(gripper_m)
    edges = [0, *[int(b) for b in boundaries], M]
    fig = new_figure(10.0, 4.6)
    axes = [fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)]
    steps = np.arange(M)
    top = np.asarray(openness if openness is not None else np.asarray(gripper_m) * 1000.0, dtype=np.float64)
    axes[0].plot(steps, top, color="#222222", lw=1.2)
    axes[0].set_ylabel("gripper openness q" if openness is not None else "gripper width (mm)", fontsize=8)
    axes[1].plot(steps, np.asarray(speed_m, dtype=np.float64) * 100.0, color=_COLORS[0], lw=1.2)
    axes[1].set_ylabel("EE speed (cm / step)", fontsize=8)
    axes[1].set_xlabel("strided step", fontsize=8)
    for ax in axes:
        for k in range(5):
            ax.axvspan(edges[k] - 0.5, edges[k + 1] - 0.5, color=_PHASE_COLORS[k], zorder=0, lw=0)
        for name, s in contacts.items():
            ax.axvline(s, color=_COLORS[1] if name != "apex" else _COLORS[3], lw=1.0)
        if truth:
            for s in truth.values():
                ax.axvline(s, color="#555555", lw=0.8, ls="--")
        ax.tick_params(labelsize=7)
        ax.set_xlim(-0.5, M - 0.5)
    for k in range(5):
        axes[0].text((edges[k] + edges[k + 1] - 1) / 2, 1.02, PHASE_LABELS[k], transform=axes[0].get_xaxis_transform(),
                     ha="center", va="bottom", fontsize=7)
    for name, s in contacts.items():
        axes[1].text(s, 0.98, name, transform=axes[1].get_xaxis_transform(), ha="left", va="top", fontsize=7,
                     color=_COLORS[1] if name != "apex" else _COLORS[3])
    note = " (dashed: synthetic truth)" if truth else ""
    fig.suptitle(f"{key}  five-phase path: {path or '?'}; solid lines: detected contacts{note}", fontsize=9)
    return fig


def prompts_figure(frame: np.ndarray, panels: dict[str, dict[str, Any]], variants: Sequence[str],
                   conditions: Sequence[str]) -> Any:
    """A first frame as each variant and condition renders it: boxes drawn on the frame where the variant renders
    them, coordinate prompts (what the model reads as numbers) overlaid dashed.

    Args:
        frame: (h, w, 3) uint8 source-resolution first frame, nothing drawn.
        panels: condition -> ``{"prompts": harness.prompts.Prompts}`` for every condition.
    """
    from ..harness.prompts import OBJECT_COLOR, TARGET_COLOR, VARIANTS, coordinate_prompts, render_boxes, rendered_roles

    rows, cols = len(conditions), len(variants)
    h, w = frame.shape[:2]
    cell_w = 1.6
    cell_h = cell_w * h / w
    fig = new_figure(cell_w * cols + 0.5, (cell_h + 0.18) * rows + 0.45, layout=None)  # a plain grid lays out fast
    fig.subplots_adjust(left=0.4 / (cell_w * cols + 0.5), right=0.995, bottom=0.01, top=1 - 0.45 / fig.get_figheight(),
                        wspace=0.04, hspace=0.18)
    colors = (np.asarray(OBJECT_COLOR) / 255.0, np.asarray(TARGET_COLOR) / 255.0)
    for r, cond in enumerate(conditions):
        p = panels[cond]["prompts"]
        for c, variant in enumerate(variants):
            ax = fig.add_subplot(rows, cols, r * cols + c + 1)
            roles = rendered_roles(variant, p)
            ax.imshow(frame if roles is None else render_boxes(frame, *roles))
            po, pt, mask = coordinate_prompts(variant, [p])
            kind = VARIANTS[variant].coordinate_kind
            for j, arr in enumerate((po, pt)):
                if not mask[0, j]:
                    continue
                v = arr[0]
                if kind == "box":
                    ax.add_patch(_rect(v, w, h, colors[j]))
                else:
                    ax.plot([v[0] * w], [v[1] * h], "x", color=colors[j], ms=6, mew=2)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(variant, fontsize=7)
            if c == 0:
                ax.set_ylabel(cond, fontsize=7)
    fig.suptitle("prompt variants (columns) x conditions (rows); solid: drawn on the frame, dashed / x: coordinates",
                 fontsize=8)
    return fig


def _rect(box: np.ndarray, w: int, h: int, color: np.ndarray) -> Any:
    from matplotlib.patches import Rectangle

    x1, y1, x2, y2 = (float(v) for v in box)
    return Rectangle((x1 * w, y1 * h), (x2 - x1) * w, (y2 - y1) * h, fill=False, ls="--", lw=1.2, ec=color)


# ----------------------------------------------------------------------------------------------------------
# gathering the arrays


def load_predictions(paths: Sequence[str | Path], gt: GroundTruth, what: str = "plot episode") -> Predictions:
    """Validated ``Predictions`` of files or folders of one model (the checks of ``spvtp-bench validate``); files
    of two models are refused in one line naming the plots that set models side by side."""
    import pyarrow.parquet as pq

    from ..scoring import expand_paths, validated
    from ..submission.contract import META_MODEL

    files = expand_paths(list(paths))
    models: dict[str, str] = {}
    for f in files:
        try:
            name = (pq.read_schema(f).metadata or {}).get(META_MODEL.encode(), b"").decode("utf-8", "replace")
        except (OSError, ValueError):
            continue  # validation says what is wrong with it
        models.setdefault(name, str(f))
    if len(models) > 1:
        shown = ", ".join(quote(m, 40) for m in list(models)[:3])
        raise SubmissionError(f"`{what}` draws one model, and these files name {len(models)} ({shown})",
                              where=str(list(models.values())[1]),
                              fix="pass one model's files (its seeds); `plot horizon A B` and `plot interventions "
                                  "A B` set models side by side")
    return validated(files, gt, allow_partial=True)


def model_label(path: str | Path, preds: Predictions, taken: Sequence[str]) -> str:
    """A model argument's legend label: a submission folder's card name, else the files' model name; the
    folder's name is added where another argument already took the label."""
    from .submissions import SUBMISSION_FILE, read_card

    label = preds.label
    p = Path(path).expanduser()
    if p.is_dir() and (p / SUBMISSION_FILE).is_file():
        card, _ = read_card(p)
        if card and isinstance(card.get("model"), str):
            label = card["model"]
    return label if label not in taken else f"{label} [{p.name}]"


def _distinct_models(models: Sequence[str | Path]) -> None:
    """Refuse a model argument given twice (the same folder or file): it would be drawn twice without a word."""
    seen: dict[Path, str] = {}
    for m in models:
        key = Path(m).expanduser().resolve()
        if key in seen:
            raise ConfigError(f"the same model is given twice ({quote(str(seen[key]), 60)} and {quote(str(m), 60)})",
                              where=str(m), fix="pass each model once")
        seen[key] = str(m)


def model_files(path: str | Path) -> list[Path]:
    """The predictions files of one model argument, read as the leaderboard reads a folder.

    A submission folder (one holding ``submission.json``) stands for the files of its ranked variant at any depth
    (``interventions/`` included; files that repeat another's rows exactly counted once); any other folder for
    its ``*.parquet`` files; a file for itself.

    Raises:
        SubmissionError: a submission folder whose files the leaderboard would not group (several variants and
            no ``primary_variant``, an unreadable file, a link outside it).
    """
    from ..scoring import expand_paths
    from .submissions import SUBMISSION_FILE, drop_identical_duplicates, inspect_submission

    p = Path(path).expanduser()
    if not (p.is_dir() and (p / SUBMISSION_FILE).is_file()):
        return expand_paths([p])
    chk = inspect_submission(p)
    folder_codes = ("no_predictions", "not_parquet", "ambiguous_variant", "unknown_variant", "outside_link")
    bad = [i for i in chk.issues if i.code in folder_codes]
    if bad or not chk.chosen:
        first = bad[0] if bad else None
        raise SubmissionError(first.message if first else "no ranked variant", where=first.file if first else str(p),
                              fix=first.fix if first else "run `spvtp-bench submit-check` on the folder")
    return drop_identical_duplicates(chk.variants[chk.primary])[0]


def load_model(path: str | Path, gt: GroundTruth) -> Predictions:
    """Validated ``Predictions`` of one model argument (``model_files``)."""
    from ..scoring import validated

    return validated(model_files(path), gt, allow_partial=True)


def pick_group(preds: Predictions, condition: str, seed: int | None) -> tuple[int | None, np.ndarray, np.ndarray]:
    """(seed, GT rows (n,), actions (n, H, 10)) of one condition and seed (default: the first seed)."""
    if condition not in preds.conditions:
        raise SubmissionError(f"the predictions have no rows under condition {quote(condition, 80)} "
                              f"(they have {', '.join(preds.conditions)})", fix="pass --condition naming one they have")
    seeds = preds.seeds(condition)
    s = seeds[0] if seed is None else seed
    if s not in seeds:
        raise SubmissionError(f"the predictions have no seed {s} under {quote(condition, 80)} (they have {seeds})",
                              fix="pass --seed naming one they have")
    rows, acts = preds.groups[(condition, s)]
    return s, np.asarray(rows), np.asarray(acts)


def episode_arrays(gt: GroundTruth, key: str | None) -> tuple[str, dict[str, Any]]:
    """The bundle's per-step arrays of episode ``key`` (default: the first validation episode)."""
    keys = sorted(gt.episodes)
    key = key or keys[0]
    if key not in gt.episodes:
        import difflib

        close = difflib.get_close_matches(key, keys, 1)
        raise SubmissionError(f"episode {quote(key, 80)} is not a validation episode of the bundle",
                              fix=(f"did you mean {close[0]!r}? " if close else "") + "pass one of its episode keys")
    return key, gt.episodes[key]


def source_episode(data_root: str | Path, key: str) -> Episode:
    """The data root's ``Episode`` of ``key`` (for pictures)."""
    from ..data.episodes import scan_data_root
    from ..errors import DataError

    eps = scan_data_root(Path(data_root).expanduser(), keys=[key]).episodes
    if not eps:
        raise DataError(f"episode {key} is not usable in this data root", where=str(data_root),
                        fix="run `spvtp-bench check DATA_ROOT`, or pass the data root the bundle was built from")
    return eps[0]


def first_frame_with_prompts(episode: Episode) -> np.ndarray:
    """(h, w, 3) source-resolution first frame with the correct prompt boxes drawn (protocol style)."""
    from ..data.dataset import EpisodeReader
    from ..harness.prompts import render_boxes

    obj, tgt = episode.annotation.normalised()
    return render_boxes(EpisodeReader(episode).first_frame_source_resolution(), obj, tgt)


def frame_at_step(episode: Episode, step: int) -> np.ndarray:
    """(h, w, 3) source-resolution frame of strided step ``step``."""
    from ..data.video import decode_frames

    return decode_frames(episode.video_path, np.array([int(episode.strided_frames[step])]), None)[0]


def synthetic_truth(data_root: str | Path | None, key: str) -> dict[str, int] | None:
    """True boundary and contact steps of a synthetic episode (``synth_truth.json``), None when unknown."""
    import json

    if data_root is None:
        return None
    path = Path(data_root).expanduser() / "synth_truth.json"
    try:
        steps = json.loads(path.read_text(encoding="utf-8"))["episodes"][key]["phase_steps"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    wanted = ("pregrasp_start", "grasp_onset", "transport_start", "placement_start", "pick_contact",
              "transport_apex", "place_contact")
    return {k: int(steps[k]) for k in wanted if k in steps}


# ----------------------------------------------------------------------------------------------------------
# one call per figure kind (what ``spvtp-bench plot KIND`` runs)


def _gt(gt_dir: str | Path | None, predictions: Sequence[str | Path] = (), models: bool = False) -> GroundTruth:
    """``gt_dir``, or the registered bundle of the predictions' protocol (``models``: each a model argument)."""
    from ..scoring import expand_paths, resolve_gt
    from ..submission import load_gt

    if gt_dir is not None:
        return load_gt(gt_dir)
    if not predictions:
        raise SubmissionError("no ground-truth bundle given", fix="pass --gt GT_DIR")
    files = [f for m in predictions for f in model_files(m)] if models else expand_paths(list(predictions))
    return resolve_gt(files, None)


def _stem(kind: str, *parts: Any) -> str:
    import re

    tail = "-".join(re.sub(r"[^A-Za-z0-9_.-]+", "_", str(p)) for p in parts if p not in (None, ""))
    return f"{kind}-{tail}" if tail else kind


def plot_episode(predictions: Sequence[str | Path], out: str | Path, gt_dir: str | Path | None = None,
                 episode: str | None = None, condition: str = "correct", seed: int | None = None,
                 data_root: str | Path | None = None) -> list[Path]:
    """The full-trajectory figure of one validation episode (default: the first); returns the PNG and PDF."""
    _require()
    gt = _gt(gt_dir, predictions)
    preds = load_predictions(predictions, gt)
    s, rows, acts = pick_group(preds, condition, seed)
    key, ep = episode_arrays(gt, episode)
    mine = gt.episode_keys[rows] == key
    if not mine.any():
        raise SubmissionError(f"the predictions hold no sample of episode {key}", fix="pass --episode naming another")
    steps, stitched = stitch_episode(ep["positions"], ep["rotations"], gt.t[rows[mine]], acts[mine])
    frame = first_frame_with_prompts(source_episode(data_root, key)) if data_root is not None else None
    fig = episode_figure(key, ep["positions"], steps, stitched, frame, model=preds.label, seed=s)
    try:
        return save_figure(fig, out, _stem("episode", key, condition if condition != "correct" else None))
    finally:
        close(fig)


def plot_chunk(predictions: Sequence[str | Path], out: str | Path, gt_dir: str | Path | None = None,
               sample_id: str | None = None, condition: str = "correct", seed: int | None = None,
               data_root: str | Path | None = None) -> list[Path]:
    """The first-chunk figure of one sample (default: the first sample of the first validation episode)."""
    _require()
    gt = _gt(gt_dir, predictions)
    preds = load_predictions(predictions, gt, "plot chunk")
    s, rows, acts = pick_group(preds, condition, seed)
    index = gt.index_of()
    if sample_id is None:
        key = sorted(gt.episodes)[0]
        cand = np.flatnonzero(gt.episode_keys == key)
        sample_id = str(gt.sample_ids[cand[np.argmin(gt.t[cand])]])
    if sample_id not in index:
        raise SubmissionError(f"sample {quote(sample_id, 80)} is not in the ground truth", fix="pass a sample id of samples.parquet")
    row = index[sample_id]
    hit = np.flatnonzero(rows == row)
    if not len(hit):
        raise SubmissionError(f"the predictions hold no row for sample {sample_id}", fix="pass --sample-id naming another")
    first = current = None
    if data_root is not None:
        ep = source_episode(data_root, str(gt.episode_keys[row]))
        first, current = first_frame_with_prompts(ep), frame_at_step(ep, int(gt.t[row]))
    label = preds.label + (f", seed {s}" if s is not None else "")
    fig = chunk_figure(sample_id, first, current, acts[hit[0]], gt.actions[row], model=label)
    try:
        return save_figure(fig, out, _stem("chunk", sample_id.replace("/", "_").replace("@", "_t")))
    finally:
        close(fig)


def model_horizon(preds: Predictions, gt: GroundTruth, condition: str) -> FloatArray:
    """(H, 3) Pos.L2 cm, Rot.geo deg, Grip.L1 mm at each future step: per seed over the samples, then mean."""
    from ..analysis.phase_scoring import horizon_curves
    from ..scoring import condition_values

    cv = condition_values(preds, gt, condition)
    curves = [horizon_curves(err, np.zeros((len(cv.rows), gt.horizon), np.int64), 1)[0][0] for err in cv.errors]
    return np.mean(curves, axis=0)


def plot_horizon(models: Sequence[str | Path], out: str | Path, gt_dir: str | Path | None = None,
                 condition: str = "correct") -> list[Path]:
    """Error against future step h, one line per model (each argument: one model's file or folder)."""
    _require()
    _distinct_models(models)
    gt = _gt(gt_dir, models[:1], models=True)
    curves: dict[str, FloatArray] = {}
    for m in models:
        preds = load_model(m, gt)
        pick_group(preds, condition, None)
        curves[model_label(m, preds, list(curves))] = model_horizon(preds, gt, condition)
    fig = horizon_figure(curves)
    try:
        return save_figure(fig, out, _stem("horizon", condition if condition != "correct" else None))
    finally:
        close(fig)


def model_effects(preds: Predictions, gt: GroundTruth, resamples: int, seed: int) -> dict[str, dict[str, Any]]:
    """Every condition's FDE change against the correct prompt with its paired bootstrap interval, on the samples
    every condition covers (``stats.pairing.common_rows``; seeds paired as ``ranking.condition_effects`` pairs)."""
    from ..metrics.core import VALUE_KEYS
    from ..scoring import condition_values
    from ..stats.pairing import common_rows
    from .ranking import condition_effects

    j = VALUE_KEYS.index("fde_cm")
    cvs = [condition_values(preds, gt, c) for c in preds.conditions]
    rows = common_rows(*(cv.rows for cv in cvs))
    values = {cv.condition: (tuple(cv.seeds), cv.values[:, np.searchsorted(cv.rows, rows), j]) for cv in cvs}
    return condition_effects(values, gt.episode_keys[rows], resamples, seed)


def plot_interventions(models: Sequence[str | Path], out: str | Path, gt_dir: str | Path | None = None,
                       resamples: int = 10_000, seed: int = 0) -> list[Path]:
    """FDE change per prompt condition with bootstrap intervals, one marker per model.

    Each model argument is read as the leaderboard reads it (``model_files``: a submission folder's
    ``interventions/`` files count); a model with no condition besides the correct prompt is refused, never
    drawn as an empty legend entry.
    """
    from ..scoring import check_bootstrap_options

    _require()
    check_bootstrap_options(resamples, seed)
    _distinct_models(models)
    gt = _gt(gt_dir, models[:1], models=True)
    effects: dict[str, dict[str, Any]] = {}
    for m in models:
        preds = load_model(m, gt)
        if "correct" not in preds.conditions:
            raise SubmissionError("the predictions have no rows under the correct prompt, the baseline of every "
                                  "change", where=str(m), fix="add the correct condition (spvtp-bench interventions)")
        per = model_effects(preds, gt, resamples, seed)
        if not per:
            raise SubmissionError(f"model {quote(preds.label, 80)} has no prompt conditions besides 'correct': nothing to draw",
                                  where=str(m), fix="add its intervention files (spvtp-bench interventions), or "
                                  "leave it out")
        effects[model_label(m, preds, list(effects))] = per
    fig = interventions_figure(effects)
    try:
        return save_figure(fig, out, "interventions")
    finally:
        close(fig)


def plot_phases(gt_dir: str | Path, out: str | Path, episode: str | None = None,
                data_root: str | Path | None = None) -> list[Path]:
    """The segmentation diagnostic of one validation episode (default: the first)."""
    from ..analysis.segmentation import segment_bundle
    from ..analysis.signals import median_filter, speed_per_step
    from ..submission import load_gt

    _require()
    gt = load_gt(gt_dir)
    key, ep = episode_arrays(gt, episode)
    bundle = segment_bundle(gt)
    seg = bundle.episodes[key]
    five, c = seg.five, seg.contacts
    g = np.asarray(ep["gripper_m"], np.float64)
    q = None
    if np.isfinite(five.motion_m) and five.motion_m > 0:
        q = (median_filter(g, bundle.five_params.median_width) - five.closed_m) / five.motion_m
    fig = phases_figure(key, g, speed_per_step(ep["positions"]), five.boundaries,
                        {"pick": c.pick_step, "apex": c.apex_step, "place": c.place_step}, openness=q,
                        path=five.path + (f" ({five.reason})" if five.reason else ""),
                        truth=synthetic_truth(data_root, key))
    try:
        return save_figure(fig, out, _stem("phases", key))
    finally:
        close(fig)


PROMPT_FIGURE_CONDITIONS = ("correct", "shuffle-target", "swap", "jitter-0.10", "scale-1.2", "missing-target")


def plot_prompts(data_root: str | Path, manifest: str | Path, out: str | Path, episode: str | None = None,
                 seed: int = 0, conditions: Sequence[str] = PROMPT_FIGURE_CONDITIONS) -> list[Path]:
    """One validation episode's first frame under every prompt variant and the given conditions."""
    from ..data.dataset import EgoSPTDataset, EpisodeReader
    from ..harness.prompts import VARIANTS, PromptConditioner, check_condition
    from ..submission import dataset_protocol_id

    _require()
    conds = [check_condition(c) for c in conditions]
    ds = EgoSPTDataset(data_root, manifest=manifest, split="val", frames=False)
    keys = [str(e.key) for e in ds.episodes]
    key = episode or (sorted(keys)[0] if keys else None)
    if key not in keys:
        raise SubmissionError(f"episode {quote(key, 80)} is not a usable validation episode", fix="pass --episode KEY")
    boxes = {str(e.key): e.annotation.normalised() for e in ds.episodes}
    cond = PromptConditioner(boxes, dataset_protocol_id(ds), seed)
    frame = EpisodeReader(ds.episodes[keys.index(key)], ds.config).first_frame_source_resolution()
    sid = f"{key}@{ds.config.history}"
    panels = {c: {"prompts": cond.prompts(c, sid, key)} for c in conds}
    fig = prompts_figure(frame, panels, list(VARIANTS), conds)
    try:
        return save_figure(fig, out, _stem("prompts", key))
    finally:
        close(fig)
