"""The report figures, drawn with matplotlib's Agg canvas (no pyplot, no global backend change).

Contract: each function takes stored results (the summary's category table, the ledger, the time
series) and writes one PNG atomically:
  energy_share_png  relative dissipation per category (the seed paper's fig. 11), horizontal bars
  power_png         dissipated power per category (stacked) and supplied power over time; the
                    net power into storage in a panel of its own (its swings dwarf the losses)
  sankey_png        energy from the sources through the categories to losses and net storage
Non-finite data (a run that blew up) never reach matplotlib: non-finite samples are left out of
the curves, non-finite energies out of the bars and bands, and the figure says what was left out;
`note` (a failed run: where it stopped) is printed on every figure. A figure whose data leave
nothing to draw still gets a PNG that says why (`placeholder_png`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch, Rectangle
from matplotlib.path import Path as MPath

from bgdsl.atomic import atomic_path
from bgdsl.report.fmt import fmt_J, fmt_pct

DPI = 120
#: At most this many points per curve in power.png (longer series are thinned evenly).
MAX_POINTS = 4000
SOURCE_COLOR, LOSS_COLOR, STORE_COLOR, RELEASE_COLOR = "#59a14f", "#e15759", "#4e79a7", "#76b7b2"
#: Component categories; green, red and blue are kept for sources, losses and storage.
PALETTE = ("#f28e2b", "#b07aa1", "#edc948", "#9c755f", "#ff9da7", "#76b7b2", "#8cd17d", "#d4a6c8",
           "#bab0ac", "#86bcb6", "#f1ce63", "#a0cbe8")
#: The categories the ledger gives to model-level elements (bgdsl.energy.ledger.MODEL_CATEGORIES).
OTHER_COLOR = "#bab0ac"
#: Sankey: categories taking less than this fraction of the energy in each are merged into one
#: "other" node — their bands would be hairlines whose labels collide.
SANKEY_GROUP_SHARE = 0.02
#: Sankey: bands carrying less than this fraction of the energy in get no label (the node says it).
SANKEY_LABEL_SHARE = 0.01
FIXED_COLORS = {"sources": SOURCE_COLOR, "losses": LOSS_COLOR, "storage": STORE_COLOR, "transmission": "#79706e"}


#: The standard library's categories get a colour of their own, the same in every figure and run;
#: other categories take the palette in the order they come.
LIBRARY_COLORS = dict(zip(("bearings", "gears", "motor", "cam_follower", "seals", "structure", "mechanisms",
                           "control", "shafts", "sensors"), PALETTE))


def category_colors(categories) -> dict[str, str]:
    out, i = {}, 0
    spare = [c for c in PALETTE if c not in LIBRARY_COLORS.values()] or list(PALETTE)
    for c in categories:
        if c in FIXED_COLORS:
            out[c] = FIXED_COLORS[c]
        elif c in LIBRARY_COLORS:
            out[c] = LIBRARY_COLORS[c]
        else:
            out[c] = spare[i % len(spare)]
            i += 1
    return out


def _note(fig: Figure, note: str | None) -> None:
    """A red line at the foot of the figure (a failed run, data left out)."""
    if note:
        fig.text(0.98, 0.012, note, fontsize=8.5, color="#b00020", ha="right", va="bottom")


#: Larger magnitudes are a blow-up, not a machine's power or energy, and beyond what matplotlib's
#: axis arithmetic survives (tick spacing over a 1e300 range overflows): drawn as left out.
PLOT_LIMIT = 1e100


def plottable(a) -> np.ndarray:
    """Which samples of `a` can be drawn: finite and within ±PLOT_LIMIT."""
    a = np.asarray(a, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.isfinite(a) & (np.abs(a) <= PLOT_LIMIT)


def finite_or_nan(a) -> np.ndarray:
    """A float copy of `a` with undrawable samples (`plottable`) as NaN: matplotlib leaves NaN
    samples out of a line."""
    a = np.array(a, dtype=float)
    a[~plottable(a)] = np.nan
    return a


def placeholder_png(path: Path, label: str, title: str, message: str, note: str | None = None) -> None:
    """A figure that only says why there is nothing to draw."""
    fig = Figure(figsize=(8.5, 2.6))
    fig._bgdsl_placeholder = True  # type: ignore[attr-defined]  # _save must not recurse on it
    _title(fig, f"{title} — {label}" if label else title, "")
    fig.text(0.5, 0.45, message, ha="center", va="center", fontsize=11, wrap=True)
    _note(fig, note)
    _save(fig, path)


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI)
    except (ValueError, OverflowError, FloatingPointError) as exc:
        # matplotlib's layout arithmetic on values the masks above let through: the report must
        # still be written, so the figure says it could not be drawn instead
        if getattr(fig, "_bgdsl_placeholder", False):
            raise
        title = fig.texts[0].get_text() if fig.texts else path.stem
        placeholder_png(path, "", title, f"this figure could not be drawn from these data ({exc})")


def _title(fig: Figure, title: str, subtitle: str) -> None:
    """Title and subtitle at fixed distances (in inches) from the top, whatever the figure's height."""
    h = fig.get_figheight()
    fig.text(0.02, 1 - 0.12 / h, title, fontsize=13, fontweight="bold", ha="left", va="top")
    fig.text(0.02, 1 - 0.45 / h, subtitle, fontsize=9.5, color="#444444", ha="left", va="top")


# ------------------------------------------------------------------ energy share


def _finite_number(x) -> bool:
    return isinstance(x, int | float) and bool(plottable(x))


def energy_share_png(path: Path, cats: dict[str, dict], totals: dict, label: str, note: str | None = None) -> None:
    left_out = [c for c, v in cats.items()
                if not (_finite_number(v["dissipated_J"]) and (v["dissipated_share"] is None
                                                               or _finite_number(v["dissipated_share"])))]
    items = [(c, v["dissipated_J"], v["dissipated_share"]) for c, v in cats.items()
             if c not in left_out and v["dissipated_J"] > 0 and v["dissipated_share"] is not None]
    if left_out:
        note = "; ".join(filter(None, [note, f"not finite, left out: {', '.join(left_out)}"]))
    colors = category_colors(cats)
    n = max(len(items), 1)
    top, bottom = 1.0, 0.6  # inches above and below the bars
    h = top + bottom + 0.5 * n + 0.3
    fig = Figure(figsize=(8.5, h))
    _title(fig, f"Relative energy dissipation per category — {label}",
           f"{fmt_J(totals['dissipated_J'])} dissipated of {fmt_J(totals['supplied_J'])} supplied; "
           f"net change of stored energy {fmt_J(totals['stored_J'])}")
    ax = fig.add_axes((0.22, bottom / h, 0.64, 1 - (top + bottom) / h))
    _note(fig, note)
    if not items:
        ax.set_axis_off()
        text = "no finite dissipated energy to show" if left_out else "no energy was dissipated"
        ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=12, transform=ax.transAxes)
        _save(fig, path)
        return
    items.reverse()  # largest on top
    y = np.arange(len(items))
    shares = [100 * s for _c, _e, s in items]
    ax.barh(y, shares, color=[colors[c] for c, _e, _s in items], height=0.62)
    ax.set_yticks(y, [c for c, _e, _s in items], fontsize=10.5)
    ax.set_xlim(0, 118)
    ax.set_xlabel("share of the dissipated energy [%]")
    for yi, (_c, e, s) in zip(y, items):
        ax.text(100 * s + 1.2, float(yi), f"{fmt_pct(s)}  ({fmt_J(e)})", va="center", fontsize=9.5)
    ax.spines[["top", "right"]].set_visible(False)
    ax.grid(axis="x", color="#dddddd", linewidth=0.6)
    ax.set_axisbelow(True)
    _save(fig, path)


# ------------------------------------------------------------------ power over time


def power_series(ledger, table) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """time, dissipated power per category (Σ X.P of its dissipating elements), supplied power
    (−Σ X.P of the sources) and net power into storage (Σ X.P of C and I) from the stored time series."""
    t = table["time"].to_numpy()
    per_cat: dict[str, np.ndarray] = {}
    supplied, stored = np.zeros_like(t), np.zeros_like(t)
    for e in ledger.elements:
        col = f"{e.element}.P"
        if col not in table:
            continue
        p = table[col].to_numpy()
        if e.role == "dissipate":
            per_cat[e.category] = per_cat.get(e.category, np.zeros_like(t)) + p
        elif e.role == "supply":
            supplied = supplied - p
        elif e.role == "store":
            stored = stored + p
    return t, per_cat, supplied, stored


def power_png(path: Path, ledger, table, cats: dict[str, dict], label: str, note: str | None = None) -> None:
    t, per_cat, supplied, stored = power_series(ledger, table)
    step = max(1, len(t) // MAX_POINTS)
    sl = slice(None, None, step)
    # stacking sums the categories: a sum that overflows is as unusable as a non-finite sample
    with np.errstate(over="ignore", invalid="ignore"):
        stack_ok = plottable(np.sum([per_cat[c] for c in per_cat], axis=0)) if per_cat else np.ones(len(t), bool)
        for v in per_cat.values():
            stack_ok &= plottable(v)
    bad = ~stack_ok | ~plottable(supplied) | ~plottable(stored) | ~plottable(t)
    if bad.any():
        t = np.where(np.isfinite(t), t, np.nan)
        per_cat = {c: np.where(stack_ok, finite_or_nan(v), np.nan) for c, v in per_cat.items()}
        supplied, stored = finite_or_nan(supplied), finite_or_nan(stored)
        note = "; ".join(filter(None, [note, f"{int(bad.sum())} of {len(bad)} samples not finite or "
                                              f"beyond ±{PLOT_LIMIT:.0e}, left out"]))
        if not np.isfinite(t).any() or np.all(bad):
            placeholder_png(path, label, "Power over time", "no finite power samples to draw", note)
            return
    colors = category_colors(cats)
    order = [c for c in cats if c in per_cat]
    has_store = bool(np.any(np.nan_to_num(stored)))
    fig = Figure(figsize=(9, 7.2 if has_store else 5))
    _title(fig, f"Power over time — {label}",
           "dissipated power per category (stacked areas) and power supplied by the sources (line)"
           + ("; below: net power into storage" if has_store else ""))
    h = fig.get_figheight()
    top_in, bottom_in = 0.85, 0.6  # inches for the title and the time axis
    if has_store:
        gap_in, store_in = 0.35, 1.9
        main_h = h - top_in - bottom_in - gap_in - store_in
        ax = fig.add_axes((0.1, (bottom_in + store_in + gap_in) / h, 0.62, main_h / h))
        ax_s = fig.add_axes((0.1, bottom_in / h, 0.62, store_in / h), sharex=ax)
    else:
        ax = fig.add_axes((0.1, bottom_in / h, 0.62, (h - top_in - bottom_in) / h))
        ax_s = None
    if order:
        ax.stackplot(t[sl], *[per_cat[c][sl] for c in order], labels=[f"dissipated: {c}" for c in order],
                     colors=[colors[c] for c in order], alpha=0.85, linewidth=0)
    if np.any(supplied):
        ax.plot(t[sl], supplied[sl], color="black", linewidth=1.3, label="supplied")
    ax.set_ylabel("power [W]")
    t_lo, t_hi = float(np.nanmin(t)), float(np.nanmax(t))
    ax.set_xlim(t_lo, t_hi if t_hi > t_lo else t_lo + 1)
    _note(fig, note)
    for a in (ax, ax_s):
        if a is not None:
            a.grid(color="#dddddd", linewidth=0.6)
            a.set_axisbelow(True)
            a.spines[["top", "right"]].set_visible(False)
    if ax_s is not None:
        ax_s.plot(t[sl], stored[sl], color=STORE_COLOR, linewidth=1.0, label="into storage (net)")
        ax_s.axhline(0.0, color="#888888", linewidth=0.6)
        ax_s.set_ylabel("into storage [W]")
        ax_s.set_xlabel("time [s]")
        ax_s.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
        for lab in ax.get_xticklabels():
            lab.set_visible(False)
    else:
        ax.set_xlabel("time [s]")
    if order or np.any(supplied):
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
    elif not has_store:
        ax.text(0.5, 0.5, "no power supplied or dissipated", ha="center", va="center", transform=ax.transAxes)
    _save(fig, path)


# ------------------------------------------------------------------ Sankey


def sankey_flows(ledger, cats: dict[str, dict], group_below: float = SANKEY_GROUP_SHARE):
    """The three columns of the Sankey diagram and the flows between them.

    left:   every source that supplied energy, and energy released from storage (a category
            whose stored energy fell over the run);
    middle: categories that consumed energy: their dissipation plus their net storage gain;
    right:  dissipated (heat), stored (net gain), absorbed by sources (a source that took energy in).
    Which source fed which category is not recorded by the ledger: sources feed every category in
    proportion (exact with one source). Categories that each take less than `group_below` of the
    energy in are merged into one node, `other_label(...)` (when there are two or more).
    Returns (left, middle, right, flows) where the columns are
    lists of (name, energy J, color) and flows (from, to, energy J, color) by name."""
    left = [(f"{e.element} ({e.kind})", e.supplied_J, SOURCE_COLOR) for e in ledger.elements
            if e.role == "supply" and e.supplied_J > 0]
    absorbed = -sum(e.supplied_J for e in ledger.elements if e.role == "supply" and e.supplied_J < 0)
    released = {c: -v["stored_J"] for c, v in cats.items() if v["stored_J"] < 0}
    if sum(released.values()) > 0:
        left.append(("released from storage", sum(released.values()), RELEASE_COLOR))
    colors = category_colors(cats)
    total_in = sum(e for _n, e, _c in left)
    cutoff = group_below * total_in
    parts = {c: (max(v["dissipated_J"], 0.0), max(v["stored_J"], 0.0)) for c, v in cats.items()}
    parts = {c: ds for c, ds in parts.items() if ds[0] + ds[1] > 0}
    small = [c for c, (d, s) in parts.items() if d + s < cutoff]
    if len(small) > 1:  # one small category keeps its own name: grouping it would hide nothing
        d_o, s_o = sum(parts[c][0] for c in small), sum(parts[c][1] for c in small)
        parts = {c: ds for c, ds in parts.items() if c not in small}
        parts[other_label(small)] = (d_o, s_o)
        colors[other_label(small)] = OTHER_COLOR
    middle, to_right = [], []
    for c, (d, s) in parts.items():
        middle.append((c, d + s, colors[c]))
        if d > 0:
            to_right.append((c, "dissipated", d, LOSS_COLOR))
        if s > 0:
            to_right.append((c, "stored (net)", s, STORE_COLOR))
    if absorbed > 0:
        middle.append(("sources (absorbing)", absorbed, SOURCE_COLOR))
        to_right.append(("sources (absorbing)", "absorbed by sources", absorbed, SOURCE_COLOR))
    right_names = [n for n in ("dissipated", "stored (net)", "absorbed by sources") if any(f[1] == n for f in to_right)]
    right = [(n, sum(f[2] for f in to_right if f[1] == n),
              {"dissipated": LOSS_COLOR, "stored (net)": STORE_COLOR}.get(n, SOURCE_COLOR)) for n in right_names]
    total_mid = sum(m[1] for m in middle)
    flows = []
    for name, e, color in left:
        for m, me, _mc in middle:
            if total_mid > 0:
                flows.append((name, m, e * me / total_mid, color))
    flows += to_right
    return left, middle, right, flows


def other_label(names) -> str:
    """The Sankey node that stands for several small categories."""
    return f"other ({len(names)}: {', '.join(names)})" if len(names) <= 3 else f"other ({len(names)} categories)"


def _band(x0: float, y0: tuple[float, float], x1: float, y1: tuple[float, float]) -> MPath:
    """A band from the vertical slot y0 = (bottom, top) at x0 to y1 at x1, with S-shaped edges."""
    xm = (x0 + x1) / 2
    verts = [(x0, y0[1]), (xm, y0[1]), (xm, y1[1]), (x1, y1[1]), (x1, y1[0]), (xm, y1[0]), (xm, y0[0]),
             (x0, y0[0]), (x0, y0[1])]
    codes = [MPath.MOVETO, MPath.CURVE4, MPath.CURVE4, MPath.CURVE4, MPath.LINETO, MPath.CURVE4, MPath.CURVE4,
             MPath.CURVE4, MPath.CLOSEPOLY]
    return MPath(verts, codes)


def _spread(ys: list[float], spacing: float) -> list[float]:
    """Label positions near `ys` (given top to bottom) at least `spacing` apart, order kept."""
    out: list[float] = []
    for y in ys:
        out.append(y if not out else min(y, out[-1] - spacing))
    return out


def sankey_png(path: Path, ledger, cats: dict[str, dict], label: str, note: str | None = None) -> None:
    left, middle, right, flows = sankey_flows(ledger, cats)
    total = sum(e for _n, e, _c in left)
    energies = [e for col in (left, middle, right) for _n, e, _c in col] + [f[2] for f in flows] + [total]
    if not all(plottable(e) for e in energies):
        placeholder_png(path, label, "Energy flow",
                        f"energies not finite or beyond ±{PLOT_LIMIT:.0e} (the run blew up): no flows to draw", note)
        return
    n = max(len(left), len(middle), len(right), 1)
    fig = Figure(figsize=(11, max(5.2, 1.8 + 0.75 * n)))
    _title(fig, f"Energy flow — {label}", f"{fmt_J(total)} in; band widths ∝ energy; % of the energy in; "
           f"categories under {fmt_pct(SANKEY_GROUP_SHARE)} each grouped, bands under "
           f"{fmt_pct(SANKEY_LABEL_SHARE)} unlabelled")
    if len(left) > 1:
        fig.text(0.02, 0.015, "With several sources, each feeds every category in proportion (the ledger does not "
                 "record which source feeds which).", fontsize=8, color="#666666")
    ax = fig.add_axes((0.0, 0.05, 1.0, 0.8))
    _note(fig, note)
    ax.set_axis_off()
    ax.set_xlim(-0.42, 1.42)
    ax.set_ylim(-0.02, 1.09)
    if total <= 0 or not flows:
        ax.text(0.5, 0.5, "no energy flowed", ha="center", va="center", fontsize=12)
        _save(fig, path)
        return
    gap, width, xs = 0.05, 0.035, (0.0, 0.5, 1.0)
    col_totals = [sum(e for _n, e, _c in col) for col in (left, middle, right)]
    scale = (1 - gap * (n - 1)) / max(col_totals)
    min_h = 0.004

    def layout(col):
        heights = [max(e * scale, min_h) for _n, e, _c in col]
        used = sum(heights) + gap * (len(col) - 1)
        y = 0.5 + used / 2  # centred vertically, top to bottom
        out = {}
        for (name, e, color), h in zip(col, heights):
            out[name] = [y - h, y, y, e, color]  # bottom, top, next free (out/in), energy, colour
            y -= h + gap
        return out

    nodes = [layout(col) for col in (left, middle, right)]
    out_free = [{k: v[1] for k, v in col.items()} for col in nodes]  # stacking cursors, top down
    in_free = [{k: v[1] for k, v in col.items()} for col in nodes]
    band_labels: list[list[list]] = [[], []]
    for a, b, e, color in flows:
        ci = 0 if a in nodes[0] else 1
        h = max(e * scale, 0.0008)
        y0t = out_free[ci][a]
        y1t = in_free[ci + 1][b]
        out_free[ci][a] -= h
        in_free[ci + 1][b] -= h
        x0, x1 = xs[ci] + width, xs[ci + 1]
        ax.add_patch(PathPatch(_band(x0, (y0t - h, y0t), x1, (y1t - h, y1t)), facecolor=color, alpha=0.38,
                               edgecolor=color, linewidth=0.4))
        # the label sits on the band's centre line near its end, where the bands into one node lie
        # side by side (the first bands end left of the middle nodes, whose labels are on their right)
        if e < SANKEY_LABEL_SHARE * total:
            continue
        u = 0.8 if ci == 0 else 0.7
        b0, b1 = (1 - u) ** 3 + 3 * u * (1 - u) ** 2, 3 * u * u * (1 - u) + u**3
        xm = (x0 + x1) / 2
        xl = x0 * (1 - u) ** 3 + 3 * xm * u * (1 - u) ** 2 + 3 * xm * u * u * (1 - u) + x1 * u**3
        band_labels[ci].append([xl, b0 * y0t + b1 * y1t - h / 2, f"{fmt_J(e)} · {fmt_pct(e / total)}"])
    # labels of thin neighbouring bands would overlap: push them apart, keeping their order
    axis_h_in = fig.get_figheight() * 0.8 / (1.09 + 0.02)
    spacing = 8 * 1.45 / 72 / axis_h_in
    for group in band_labels:
        group.sort(key=lambda lab: -lab[1])
        for prev, lab in zip(group, group[1:]):
            lab[1] = min(lab[1], prev[1] - spacing)
        for x, y, text in group:
            ax.text(x, y, text, ha="center", va="center", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    node_spacing = 2 * 9.5 * 1.3 / 72 / axis_h_in  # two lines of 9.5 pt: a node's name and energy
    lowest = 0.0
    for ci, col in enumerate(nodes):
        ys = _spread([(y0 + y1) / 2 for y0, y1, _f, _e, _c in col.values()], node_spacing)
        for (name, (y0, y1, _f, e, color)), yl in zip(col.items(), ys):
            ax.add_patch(Rectangle((xs[ci], y0), width, y1 - y0, facecolor=color, edgecolor="#333333",
                                   linewidth=0.6))
            text = f"{name}\n{fmt_J(e)} ({fmt_pct(e / total)})"
            lowest = min(lowest, yl - node_spacing / 2)
            if ci == 0:
                ax.text(xs[ci] - 0.015, yl, text, ha="right", va="center", fontsize=9.5)
            elif ci == 2:
                ax.text(xs[ci] + width + 0.015, yl, text, ha="left", va="center", fontsize=9.5)
            else:
                ax.text(xs[ci] + width + 0.012, yl, text, ha="left", va="center", fontsize=9,
                        fontweight="bold", bbox={"boxstyle": "round,pad=0.2", "facecolor": "white",
                                                 "edgecolor": "none", "alpha": 0.85})
    for group in band_labels:
        lowest = min([lowest, *(y - spacing / 2 for _x, y, _t in group)])
    ax.set_ylim(min(-0.02, lowest - 0.01), 1.09)  # labels pushed down stay inside the figure
    for ci, head in enumerate(("sources", "categories", "where it ends")):
        ax.text(xs[ci] + width / 2, 1.06, head, ha="center", va="bottom", fontsize=10.5, color="#555555",
                style="italic")
    _save(fig, path)


# ------------------------------------------------------------------ comparison across variants


def comparison_png(path: Path, summaries: list[dict], cats: list[str]) -> None:
    """Dissipated energy of every variant as one horizontal bar, stacked by category (`cats`, in
    that order, one colour each); a failed run's bar is hatched and
    labelled as partial. Non-finite energies are left out and said so."""
    names = [s["variant"]["name"] for s in summaries]
    colors = category_colors(cats)
    left_out: list[str] = []
    values: dict[str, list[float]] = {c: [] for c in cats}
    for s in summaries:
        for c in cats:
            e = (s.get("by_category") or {}).get(c, {}).get("dissipated_J", 0.0) or 0.0
            if not _finite_number(e):
                left_out.append(f"{s['variant']['name']}/{c}")
                e = 0.0
            values[c].append(max(float(e), 0.0))
    n = max(len(names), 1)
    top, bottom = 1.0, 0.7
    h = top + bottom + 0.42 * n + 0.3
    fig = Figure(figsize=(10, max(h, 3.2)))
    h = fig.get_figheight()
    model = summaries[0]["model"]["name"] if summaries else ""
    _title(fig, f"Dissipated energy by category — {model}",
           "one bar per variant, stacked by category; the total is written at the end of the bar")
    ax = fig.add_axes((0.2, bottom / h, 0.56, 1 - (top + bottom) / h))
    note = f"not finite, left out: {', '.join(left_out)}" if left_out else None
    _note(fig, note)
    y = np.arange(len(names))[::-1]  # the first variant on top
    acc = np.zeros(len(names))
    for c in cats:
        v = np.array(values[c])
        if not v.any():
            continue
        ax.barh(y, v, left=acc, color=colors[c], height=0.64, label=c, edgecolor="white", linewidth=0.5)
        acc += v
    failed = [i for i, s in enumerate(summaries) if s.get("status") != "ok"]
    for i in failed:
        ax.barh(y[i], acc[i], height=0.64, fill=False, hatch="//", edgecolor="#b00020", linewidth=0)
    ax.set_yticks(y, [f"{nm} (failed: partial)" if i in failed else nm for i, nm in enumerate(names)],
                  fontsize=10)
    xmax = float(acc.max()) if len(acc) and acc.max() > 0 else 1.0
    ax.set_xlim(0, 1.18 * xmax)
    for yi, total in zip(y, acc):
        ax.text(total + 0.01 * xmax, yi, fmt_J(total), va="center", fontsize=9)
    ax.set_xlabel("dissipated energy [J]")
    ax.spines[["top", "right"]].set_visible(False)
    ax.grid(axis="x", color="#dddddd", linewidth=0.6)
    ax.set_axisbelow(True)
    if acc.any():
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False, title="category")
    _save(fig, path)
