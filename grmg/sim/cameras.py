"""The scene's two camera names: what every observation renders, every episode stores and every
dataset sample carries. Its own module so that the episode format can name them without importing
MuJoCo (``grmg.sim.env`` does)."""

CAMERAS = ("static", "wrist")
