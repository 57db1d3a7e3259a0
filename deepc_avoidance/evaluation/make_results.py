"""
The steps of ``make results`` (``docs/make_results.sh``) that are not ``benchmark`` runs.

Usage::

    python -m deepc_avoidance.evaluation.make_results axis-scenarios BASE.yaml DIR
    python -m deepc_avoidance.evaluation.make_results report DIR MC_SEEDS MC_SEED0 > RESULTS.md
    python -m deepc_avoidance.evaluation.make_results readme DIR README.md > README.new

``axis-scenarios`` writes the symmetric-axis approaches (the base scenario with the vehicle
``AXIS_OFFSETS_M`` off the axis) into DIR; ``report`` prints docs/RESULTS.md and ``readme``
the README with its results block replaced, both computed from the files in DIR.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional, Sequence

from deepc_avoidance.evaluation.report import readme_results, results_report, splice_readme

AXIS_OFFSETS_M = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
"""Lateral offsets of the vehicle start from the symmetry axis [m]."""


def write_axis_scenarios(base_path: str, directory: str) -> List[str]:
    """Write ``axis_<offset>.yaml`` per offset of ``AXIS_OFFSETS_M`` into ``directory``."""
    import yaml
    with open(base_path, encoding='utf-8') as f:
        base = yaml.safe_load(f)
    written = []
    for off in AXIS_OFFSETS_M:
        doc = dict(base)
        doc['name'] = f'axis_offset_{off:g}m'
        doc['description'] = f'symmetric_axis with the vehicle {off:g} m off the axis'
        doc['vehicle'] = dict(base['vehicle'], y=off)
        path = f'{directory}/axis_{off:05.1f}.yaml'
        with open(path, 'w') as f:
            yaml.safe_dump(doc, f)
        written.append(path)
    return written


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='make_results', description=__doc__.split('\n\n')[0])
    sub = p.add_subparsers(dest='step', required=True)
    axis = sub.add_parser('axis-scenarios', help='write the symmetric-axis approaches')
    axis.add_argument('base')
    axis.add_argument('directory')
    report = sub.add_parser('report', help='print docs/RESULTS.md')
    report.add_argument('directory')
    report.add_argument('mc_seeds', type=int)
    report.add_argument('mc_seed0', type=int)
    readme = sub.add_parser('readme', help='print the README with its results block replaced')
    readme.add_argument('directory')
    readme.add_argument('readme')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run one step; return the exit status."""
    args = _parser().parse_args(argv)
    if args.step == 'axis-scenarios':
        write_axis_scenarios(args.base, args.directory)
    elif args.step == 'report':
        sys.stdout.write(results_report(args.directory, mc_seeds=args.mc_seeds,
                                        mc_seed0=args.mc_seed0))
    else:
        with open(args.readme, encoding='utf-8') as f:
            text = f.read()
        sys.stdout.write(splice_readme(text, readme_results(args.directory)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
