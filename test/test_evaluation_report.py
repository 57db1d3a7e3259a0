"""Tests of deepc_avoidance.evaluation.report (RESULTS.md and the README block), no runs."""

import json
import os

from deepc_avoidance.evaluation import report, tasks
import pytest


def _row(scenario, method, path, peak, *, reached=True, collision=False, seed=None, sides=0):
    row = dict.fromkeys(tasks.CONTRACT_FIELDS + tasks.EXTRA_FIELDS)
    row.update(scenario=scenario, method=method, reached=reached, collision=collision,
               path_length=path, max_abs_turn_rate=peak, mean_abs_turn_rate=peak / 10,
               side_switches=sides, near_misses=0, seed=seed, max_turn_rate=0.5, steps=10,
               failure=None if reached and not collision else 'collision: test')
    return row


def _write_results(directory, paper, axis, mc):
    perf_rows = [{'obstacles': n, 'mean_step_us': 10.0 * n, 'p99_step_us': 20.0 * n,
                  'method': 'geometric', 'steps': 5, 'build_ms': 1.0, 'timed': 'x',
                  'loop_sim_s_per_wall_s': 600.0} for n in (1, 10, 100, 1000)]
    for name, rows in (('paper.json', paper), ('library.json', paper), ('axis.json', axis),
                       ('montecarlo.json', mc), ('perf.json', perf_rows)):
        (directory / name).write_text(json.dumps(rows))


def test_results_report_verdicts_follow_the_numbers(tmp_path):
    paper = [_row('a', 'geometric', 90.0, 0.08), _row('a', 'dipole', 100.0, 0.3),
             _row('c', 'geometric', 150.0, 0.08), _row('c', 'dipole', 100.0, 0.3),
             _row('b', 'geometric', 101.0, 0.2), _row('b', 'dipole', 100.0, 0.3),
             _row('a', 'geometric_2005', 95.0, 0.5), _row('b', 'geometric_2005', 99.0, 0.5)]
    axis = [_row('axis_offset_1m', 'geometric', 100.0, 0.05),
            _row('axis_offset_1m', 'dipole', 101.0, 0.25)]
    mc = [_row('random_0', 'geometric', 10.0, 0.1, seed=0),
          _row('random_1', 'geometric', 10.0, 0.1, seed=1, collision=True)]
    paper[2]['goal_required'] = paper[3]['goal_required'] = False
    _write_results(tmp_path, paper, axis, mc)
    text = report.results_report(str(tmp_path), mc_seeds=2)
    assert 'longer on 2: c (1.500), b (1.010)' in text
    assert 'mean 0.955 over 2' in text
    assert 'above 0.1 rad/s on 1: b (0.200)' in text
    assert '0.6 x the dipole\'s": met' in text
    assert '1 collisions, 100.0 % reached -> **not met**' in text
    assert 'random_1 (seed 1) [geometric]: collision: test' in text
    assert 'target <= 100: met' in text and 'linear: met' in text


def test_readme_block_is_spliced_between_the_markers_and_only_there(tmp_path):
    paper = [_row('paper_course', 'geometric', 90.0, 0.08),
             _row('paper_course', 'dipole', 100.0, 0.3),
             _row('symmetric_axis', 'geometric', 50.0, 0.05, sides=0)]
    axis = [_row('axis_offset_1m', 'geometric', 100.0, 0.05),
            _row('axis_offset_1m', 'dipole', 101.0, 0.25)]
    mc = [_row('random_4', 'geometric', 10.0, 0.1, seed=4)]
    _write_results(tmp_path, paper, axis, mc)
    (tmp_path / 'revision.txt').write_text('abc1234\n')
    block = report.readme_results(str(tmp_path))
    assert block.startswith(report.README_BEGIN) and block.rstrip().endswith(
        report.README_END)
    assert '| geometric | yes | no |' in block and '| 90.0 | 0.080 |' in block
    assert 'source revision `abc1234`' in block
    assert '`benchmark --random 1 --seed 4`' in block
    assert 'mean 0.900 (+10.0 % shorter), longer on 0' in block
    text = f'# T\n\nbefore\n{report.README_BEGIN}\nold numbers\n{report.README_END}\nafter\n'
    spliced = report.splice_readme(text, block)
    assert 'old numbers' not in spliced
    assert spliced.startswith('# T\n\nbefore\n') and spliced.endswith('\nafter\n')
    assert report.splice_readme(spliced, block) == spliced          # idempotent
    with pytest.raises(ValueError, match='results markers'):
        report.splice_readme('# no markers\n', block)


def test_readme_results_block_is_what_docs_results_says():
    # The README's numbers are not typed in: they are make results' block from docs/results.
    root = os.path.join(os.path.dirname(__file__), '..')
    with open(os.path.join(root, 'README.md'), encoding='utf-8') as f:
        text = f.read()
    block = report.readme_results(os.path.join(root, 'docs', 'results'))
    begin = text.index(report.README_BEGIN)
    end = text.index(report.README_END) + len(report.README_END)
    assert text[begin:end] == block.rstrip('\n')
