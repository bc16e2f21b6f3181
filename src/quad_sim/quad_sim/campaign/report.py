"""A finished campaign's results: one table, its statistics and figures.

:func:`write_results` merges ``DIR/chunks/*.parquet`` into
``DIR/results.parquet`` (sorted by world, then set), and writes

- ``DIR/summary.csv``: per set and figure, n, mean and 95th percentile
  with their bootstrap intervals, and the median;
- ``DIR/summary.md``: the failure probability and P(mass-change deviation
  > threshold) with exact binomial intervals, the per-figure table, and
  the paired differences between the sets;
- ``DIR/figures/``: ``cdf.png`` (the distribution of each figure per set),
  ``sensitivity_<figure>.png`` (each figure against each sampled
  quantity) and ``failures.png`` (the failure map: the share of failed
  worlds over bins of each sampled quantity).
"""

from __future__ import annotations

import csv
import math
from itertools import combinations
from pathlib import Path

import numpy as np

from quad_sim.campaign.flights import METRICS
from quad_sim.campaign.spec import CampaignSpec
from quad_sim.campaign.stats import (binomial_interval, bootstrap_interval,
                                     paired_differences, percentile)

#: Bins of a sampled quantity in the failure map (equal numbers of worlds).
FAILURE_BINS = 8

#: How each figure is shown: label, unit, and the factor to that unit.
DISPLAY = {
    'mass_change_deviation_m': ('mass-change deviation', 'mm', 1e3),
    'settling_z_s': ('take-off settling z', 's', 1.0),
    'overshoot_z_pct': ('take-off overshoot z', '%', 1.0),
    'settling_xy_s': ('take-off settling xy', 's', 1.0),
    'overshoot_xy_pct': ('take-off overshoot xy', '%', 1.0),
    'final_error_m': ('final error', 'mm', 1e3),
    'path_rms_m': ('path RMS after settle', 'mm', 1e3),
    'mass_settle_s': ('m-hat settling after a drop', 's', 1.0),
    'mass_peak_error_pct': ('m-hat peak error', '%', 1.0),
    'mass_final_error_pct': ('m-hat error over the last second', '%', 1.0),
    'saturated_s': ('time asking beyond the rotor limits', 's', 1.0),
}


def read_table(out: Path):
    """The merged rows of ``out/chunks`` as a pyarrow Table, sorted by (flight, controller)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    files = sorted((out / 'chunks').glob('chunk-*.parquet'))
    table = pa.concat_tables([pq.read_table(f) for f in files])
    return table.sort_by([('flight', 'ascending'), ('controller', 'ascending')])


def columns(table, spec: CampaignSpec) -> dict[str, dict[str, np.ndarray]]:
    """Per set, each column as an array over the worlds in order (the pairs align)."""
    arrays = {c: np.asarray(table.column(c).to_pylist()) for c in table.column_names}
    return {name: {c: values[arrays['controller'] == name] for c, values in arrays.items()}
            for name in spec.controllers}


def write_results(spec: CampaignSpec, out: Path) -> str:
    """Merge, summarise and plot a finished campaign; return ``summary.md``'s text."""
    import pyarrow.parquet as pq
    table = read_table(out)
    pq.write_table(table, out / 'results.parquet')
    by_set = columns(table, spec)
    rng = np.random.default_rng([spec.seed, 2 ** 20])    # the intervals' resamples
    rows, lines = [], []
    lines += [f'# Campaign `{spec.name}`: {spec.flights} worlds x '
              f'{len(spec.controllers)} controller sets', '',
              spec.description, '',
              f'Scenario `{spec.scenario}`, base conditions `{spec.conditions}`, seed '
              f'{spec.seed}, {spec.duration_s:g} s flights on the batch engine, judged on '
              f'the truth. Sampled per world: {", ".join(n for n, _ in spec.sample)} and the '
              'sensor-noise seed. Intervals: 95 %, exact binomial for probabilities, '
              'percentile bootstrap (2,000 resamples) otherwise.', '']
    threshold_mm = spec.limits.deviation_threshold_m * 1e3
    lines += ['| set | worlds | failed | P(failure) | P(deviation > '
              f'{threshold_mm:g} mm) | worlds with a release |', '|---|---|---|---|---|---|']
    for name, data in by_set.items():
        n = len(data['flight'])
        failed = int(np.sum(data['failed']))
        deviation = data['mass_change_deviation_m'][~data['failed']]
        released = deviation[np.isfinite(deviation)]
        above = int(np.sum(released > spec.limits.deviation_threshold_m))
        lines.append(f'| `{name}` | {n} | {failed} | '
                     f'{binomial_interval(failed, n).text(100.0, 1)} % | '
                     f'{binomial_interval(above, len(released)).text(100.0, 1)} % | '
                     f'{len(released)} |')
    reasons = {name: {r: int(np.sum(data['failure'] == r)) for r in set(data['failure']) if r}
               for name, data in by_set.items()}
    if any(reasons.values()):
        lines += ['', 'Failures by reason: ' + '; '.join(
            f'`{name}` ' + ', '.join(f'{r} {k}' for r, k in sorted(v.items()))
            for name, v in reasons.items() if v) + '.']
    table = {}        # metric -> [mean, p95] texts per set
    for metric in METRICS:
        label, unit, scale = DISPLAY[metric]
        cells = []
        for name, data in by_set.items():
            values = data[metric][~data['failed']].astype(float)
            finite = values[np.isfinite(values)]
            mean = bootstrap_interval(finite, np.mean, rng)
            p95 = bootstrap_interval(finite, percentile(95.0), rng)
            never = int(np.sum(np.isinf(values)))
            rows.append({'controller': name, 'metric': metric, 'unit': unit, 'n': mean.n,
                         'never_settled': never,
                         'mean': mean.value * scale, 'mean_low': mean.low * scale,
                         'mean_high': mean.high * scale,
                         'p50': float(np.median(finite)) * scale if finite.size else math.nan,
                         'p95': p95.value * scale, 'p95_low': p95.low * scale,
                         'p95_high': p95.high * scale})
            note = f' ({never} never)' if never else ''
            cells += [mean.text(scale) + note, p95.text(scale)]
        if any(cell != '-' for cell in cells):
            table[metric] = cells
    lines += [''] + _figure_table(table, list(by_set))
    pairs = compared_pairs(spec.controllers)
    if pairs:
        lines += ['', 'Paired differences (the same worlds; lower is better; neither failed'
                  + ('' if len(spec.controllers) <= WIDE_SETS else
                     f'; each set against `{spec.controllers[0]}` and '
                     f'`{spec.controllers[-1]}`') + '):',
                  '', '| figure | pair | mean A - B | A better in |', '|---|---|---|---|']
        for metric in METRICS:
            label, unit, scale = DISPLAY[metric]
            for a, b in pairs:
                ok = ~by_set[a]['failed'] & ~by_set[b]['failed']
                difference = paired_differences(
                    np.where(ok, by_set[a][metric].astype(float), np.nan),
                    np.where(ok, by_set[b][metric].astype(float), np.nan), rng)
                if difference is not None:
                    lines.append(f'| {label} ({unit}) | `{a}` - `{b}` | '
                                 f'{difference.mean.text(scale)} | '
                                 f'{100.0 * difference.a_better:.0f} % of {difference.n} |')
    with open(out / 'summary.csv', 'w', newline='', encoding='utf-8') as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = '\n'.join(lines) + '\n'
    (out / 'summary.md').write_text(text, encoding='utf-8')
    write_figures(spec, by_set, out / 'figures')
    return text


#: Up to this many sets: one column pair per set and every pair compared.
WIDE_SETS = 3


def compared_pairs(controllers) -> list[tuple[str, str]]:
    """Every pair of up to :data:`WIDE_SETS` sets; beyond, each set against the first
    and the last of the spec's list (the proposed set and the baseline, say)."""
    if len(controllers) <= WIDE_SETS:
        return list(combinations(controllers, 2))
    first, last = controllers[0], controllers[-1]
    middle = controllers[1:-1]
    return [(first, c) for c in (*middle, last)] + [(c, last) for c in middle]


def _figure_table(table: dict, sets: list[str]) -> list[str]:
    """Mean and p95 per figure and set: a column pair per set, or (many sets) a row each."""
    if len(sets) <= WIDE_SETS:
        return (['| figure | ' + ' | '.join(f'`{s}` mean | `{s}` p95' for s in sets) + ' |',
                 '|---|' + '---|---|' * len(sets)] +
                [f'| {DISPLAY[m][0]} ({DISPLAY[m][1]}) | ' + ' | '.join(cells) + ' |'
                 for m, cells in table.items()])
    lines = ['| figure | set | mean | p95 |', '|---|---|---|---|']
    for metric, cells in table.items():
        for k, name in enumerate(sets):
            if cells[2 * k] != '-':
                label = f'{DISPLAY[metric][0]} ({DISPLAY[metric][1]})' if k == 0 else ''
                lines.append(f'| {label} | `{name}` | {cells[2 * k]} | {cells[2 * k + 1]} |')
    return lines


def write_figures(spec: CampaignSpec, by_set: dict, directory: Path) -> list[Path]:
    """``cdf.png``, ``sensitivity_<figure>.png`` and ``failures.png`` (module docstring)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    shown = [m for m in METRICS if any(np.any(np.isfinite(d[m].astype(float)))
                                       for d in by_set.values())]
    cols = 3
    fig, axes = plt.subplots(math.ceil(len(shown) / cols), cols,
                             figsize=(11, 2.8 * math.ceil(len(shown) / cols)), squeeze=False)
    for ax, metric in zip(axes.flat, shown):
        label, unit, scale = DISPLAY[metric]
        right = 0.0
        for name, data in by_set.items():
            flown = data[metric][~data['failed']].astype(float) * scale
            flown = flown[~np.isnan(flown)]            # inf (never settled) stays in the count
            values = np.sort(flown[np.isfinite(flown)])
            if values.size:
                # Over every flown world with the figure: the curve ends below 1 by the
                # share that never settled.
                ax.step(values, np.arange(1, values.size + 1) / flown.size, where='post',
                        label=name)
                right = max(right, float(np.percentile(values, 99.0)))
        if metric == 'mass_change_deviation_m':
            ax.axvline(spec.limits.deviation_threshold_m * 1e3, color='k', lw=0.8, ls=':')
        if right > 0.0:       # every figure is >= 0
            ax.set_xlim(0.0, right * 1.05)
        ax.set_xlabel(f'{label} ({unit})')
        ax.set_ylabel('fraction of worlds')
        ax.set_ylim(0.0, 1.02)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(shown):]:
        ax.set_visible(False)
    axes.flat[0].legend()
    fig.suptitle(f'{spec.name}: distribution over the {spec.flights} sampled worlds each set '
                 'flew without failing (x up to the 99th percentile)')
    fig.tight_layout()
    written.append(directory / 'cdf.png')
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    sampled = [n for n, _ in spec.sample]
    if sampled:
        rows_ = math.ceil(len(sampled) / cols)
        for metric in shown:
            label, unit, scale = DISPLAY[metric]
            fig, axes = plt.subplots(rows_, cols, figsize=(11, 2.8 * rows_), squeeze=False)
            for ax, quantity in zip(axes.flat, sampled):
                for name, data in by_set.items():
                    y = np.where(data['failed'], np.nan, data[metric].astype(float) * scale)
                    ax.scatter(data[f'sample.{quantity}'], y, s=4, alpha=0.5, label=name)
                if metric == 'mass_change_deviation_m':
                    ax.axhline(spec.limits.deviation_threshold_m * 1e3, color='k', lw=0.8,
                               ls=':')
                ax.set_xlabel(quantity)
                ax.set_ylabel(f'{label} ({unit})', fontsize=8)
                ax.grid(alpha=0.3)
            for ax in list(axes.flat)[len(sampled):]:
                ax.set_visible(False)
            axes.flat[0].legend(markerscale=3)
            fig.suptitle(f'{label} ({unit}) against each sampled quantity (failed worlds left '
                         'out)')
            fig.tight_layout()
            written.append(directory / f'sensitivity_{metric}.png')
            fig.savefig(written[-1], dpi=110)
            plt.close(fig)

        # The failure map: the share of failed worlds per bin of each sampled quantity.
        fig, axes = plt.subplots(rows_, cols, figsize=(11, 2.8 * rows_), squeeze=False)
        for ax, quantity in zip(axes.flat, sampled):
            values = next(iter(by_set.values()))[f'sample.{quantity}'].astype(float)
            edges = np.unique(np.quantile(values, np.linspace(0.0, 1.0, FAILURE_BINS + 1)))
            if edges.size < 2:
                edges = np.array([values.min() - 0.5, values.max() + 0.5])
            centres = 0.5 * (edges[:-1] + edges[1:])
            for name, data in by_set.items():
                bins = np.clip(np.searchsorted(edges, values, side='right') - 1, 0,
                               edges.size - 2)
                share = [100.0 * np.mean(data['failed'][bins == b]) if np.any(bins == b)
                         else np.nan for b in range(edges.size - 1)]
                ax.plot(centres, share, marker='o', ms=3, label=name)
            ax.set_xlabel(quantity)
            ax.set_ylabel('failed (% of worlds)')
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(sampled):]:
            ax.set_visible(False)
        axes.flat[0].legend()
        fig.suptitle('failure map: failed worlds per bin (equal counts) of each sampled quantity')
        fig.tight_layout()
        written.append(directory / 'failures.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written
