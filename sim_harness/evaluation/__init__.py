"""Evaluation at scale (issue 9): ``v2v eval``, metrics, baselines, figures, report.

Public API: :func:`sim_harness.evaluation.runner.evaluate_task` (one scene, every method),
:func:`sim_harness.evaluation.metrics.aggregate`, :func:`sim_harness.evaluation.report.write_report`,
:func:`sim_harness.evaluation.figures.write_scene_figures` (the demo's figures).
"""
