"""Cueing fidelity: metrics, perception models, baselines, evaluation, reports, tuning."""
