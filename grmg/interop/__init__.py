"""Moving episodes between our MCAP recordings folder and other robot-learning formats.

Each format has a sub-package (``grmg.interop.lerobot``); they read and write through
``grmg.episodes`` and never import torch, so converting data needs no learning stack.
"""
