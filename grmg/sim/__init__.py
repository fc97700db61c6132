"""MuJoCo tabletop benchmark: scene, EE controller, tasks, scripted expert. No torch here."""
