"""A node's summary (its exit counters) as one line a person reads.

Every node prints its summary at exit (:func:`quad_common.node_base.print_summary`)
and ``run_scenario`` prints every node's at the end of a run: both through
:func:`summary_line`, so a counter reads the same in both places.
"""

from __future__ import annotations

from typing import Any, Optional

#: How a field of a node's summary reads in its summary line (a format of the
#: value). A field not listed reads generically: its name in words and its value.
SUMMARY_FIELDS = {
    'ticks': '{} ticks', 'missed_deadlines': '{} missed deadlines',
    'rejected_messages': '{} rejected messages', 'core_faults': '{} core faults',
    'saturated_ticks': 'saturated {} ticks', 'failsafe_activations': 'failsafe {} activations',
    'failsafe_ticks': 'failsafe for {} ticks', 'late_inputs': '{} late inputs',
    'late_events': '{} late events', 'late_setpoints': '{} late setpoints',
    'setpoints_applied': '{} setpoints applied', 'stale_terms': '{} stale altitude terms',
    'restarts': 'restarted {} times', 'geofence_breaches': '{} geofence breaches',
    'time_mode_refusals': '{} time-mode refusals',
    'wall_ticking_s': 'ticked for {:.2f} s of wall time', 'sim_time_s': 'to sim time {:.2f} s',
    'final_mass_kg': 'final mass {:.2f} kg', 'messages': '{} messages',
    'wall_s': '{:.2f} s of wall time', 'cpu_s': '{:.2f} s of CPU',
    'published': 'published {} commands', 'resent_setpoints': '{} setpoints resent',
}
#: Summary fields the summary line leaves out (said elsewhere, or no news).
_SUMMARY_SKIPPED = ('node', 'mode', 'bag', 'scenario', 'log_time')
#: Unit of a measurement, from its key's suffix (``_ms`` before ``_s``).
_UNIT_SUFFIXES = (('_ms', 'ms'), ('_s', 's'), ('_kg', 'kg'), ('_m', 'm'), ('_n', 'N'))


def _field_text(key: str, value) -> str:
    words = key.replace('_', ' ')
    if key == 'closed':
        return 'bag closed' if value else 'bag NOT closed'
    if key == 'topics' and isinstance(value, dict):
        return f'on {sum(1 for count in value.values() if count)} of {len(value)} topics'
    if key in SUMMARY_FIELDS and not isinstance(value, (bool, dict, list)):
        try:
            return SUMMARY_FIELDS[key].format(value)
        except (TypeError, ValueError):     # e.g. None where a number was expected
            return f'{words} {value}'
    if isinstance(value, bool):
        return words if value else f'not {words}'
    if isinstance(value, int):
        return f'{value} {words}'
    if isinstance(value, float):
        for suffix, unit in _UNIT_SUFFIXES:
            if key.endswith(suffix):
                return f'{key[:-len(suffix)].replace("_", " ")} {value:.4g} {unit}'
        return f'{words} {value:.4g}'
    if isinstance(value, (dict, list)):
        return f'{words}: {len(value)} entries'
    return f'{words} {value}'


def summary_line(name: Optional[str], summary: dict[str, Any], with_mode: bool = False) -> str:
    """One readable line of a node's summary: ``quad_sim: 1500 ticks, 0 missed deadlines, ...``.

    ``name`` None: the summary's own ``node``. ``with_mode``: the time mode
    closes the line in brackets (a node's own line at exit; a run prints
    its mode once, above the lines).
    """
    name = name or summary.get('node', 'node')
    mode = f' ({summary["mode"]})' if with_mode and summary.get('mode') else ''
    summary = dict(summary)
    if 'published' in summary and 'total' in summary:     # the scenario player's
        summary['published'] = f'{summary["published"]} of {summary.pop("total")}'
    fields = [_field_text(k, v) for k, v in summary.items()
              if k not in _SUMMARY_SKIPPED and v is not None]
    return f'{name}: {", ".join(fields) or "no counters"}{mode}'
