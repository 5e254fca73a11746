"""Figures and (next) the HTML report. Needs the ``report`` extra (matplotlib, Jinja2)."""
