"""Presentation: Rerun recordings and live streams (the only code that talks to Rerun), and figures."""
