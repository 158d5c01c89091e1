"""The smallest valid scenario TOML, shared by the scenario and CLI tests (a plain
module: pytest puts tests/ on sys.path)."""

MINIMAL = """
[mission]
start = [0.0, 0.0]
goals = [[2.0, 0.0]]
altitude = 1.0
max_speed = 1.0
goal_tolerance = 0.05

[[obstacles]]
position = [1.0, 1.0]
radius = 0.1

[uncertainty]
sensor = 1e-4
input = 0.0025
wind = [0.01, 0.01]

[schedule]
horizon = 2.0
reach_sets = 20
deviation = 0.25
"""
