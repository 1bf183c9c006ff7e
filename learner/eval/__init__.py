"""Evaluation: matches between learned and scripted players, Wilson intervals, Ray-parallel
matches, cross-play tables and plots."""
