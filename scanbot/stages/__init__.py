"""Pipeline stages: plain data in, plain data out. Each takes the sub-specs it needs; the
commands (scanbot.commands) and the experiments (scanbot.experiments) wire them:

    scan -> calibrate -> reconstruct -> estimate (+ fuse) -> results
"""
