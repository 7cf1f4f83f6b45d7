"""Studies built on the orchestrator: the paper's scenarios, its reproduction, robustness campaigns.

The orchestrator (``orchestrator/``) knows FMI and SSP only; what a settling time or a roll channel is lives here.
"""
