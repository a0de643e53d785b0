"""reliability: Monte Carlo success probability, runners, result store, sensitivity.

Built by issue 3; empty so far.
"""
