"""Tests of deepc_avoidance.evaluation.plots (file names of benchmark --plot)."""

from deepc_avoidance.evaluation import plots


def test_plot_names():
    assert plots.plot_names('out/p.png', ['a']) == {'a': ('out/p.png',
                                                          'out/p_turn_rate.png')}
    names = plots.plot_names('out/p.png', ['a', 'b'])
    assert names['b'] == ('out/p_b.png', 'out/p_b_turn_rate.png')
