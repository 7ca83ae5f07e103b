"""Simulator of a motorcycle field campaign: vehicle truth, sensor models and log writers.

Roll comes from the dynamics of the turn (steady-turn balance with toroidal tyres and a lagging
rider), never from the estimator's formula, so estimating it is a real test.
"""
