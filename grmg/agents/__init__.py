"""Closed-loop agents behind grmg.sim.runner.Agent: the GR-MG agent (a goal generator and a policy),
its factory that loads them from checkpoints once per process, the temporal ensemble, the random
baseline and the unseen-instruction phrasings. The scripted expert is in grmg.sim.expert, since data
generation drives it too."""
