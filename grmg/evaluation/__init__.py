"""Evaluation: CALVIN-style chains (one chain, many chains, the worker processes) and offline
goal-image scoring. The agents it evaluates live in grmg.agents and grmg.sim.expert."""
