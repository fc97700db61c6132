"""Closed-loop agents and CALVIN-style chain evaluation."""
