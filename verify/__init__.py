"""Verification campaigns, compliance reports and the paper's figures reproduced.

``python -m verify campaign [CAMPAIGN.toml]`` plans, re-checks, Monte-Carlo checks and (mock)
flies every point of a campaign, storing each run in SQLite (``verify.store``) and writing a
compliance report (``verify.report``); ``python -m verify paper`` regenerates the paper's
Figs. 2-8 (``verify.paper``). Data flows one way: scenario -> plan -> verification -> report.
"""
