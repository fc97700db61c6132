"""The browser workbench (viser). It depends on grmg; grmg never imports it."""
