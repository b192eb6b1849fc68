"""What runs the student files (above them in the layers; main.py and the benchmarks call it).

    jobs             what one `python main.py` command runs, and how it stops
    methods          the methods and ablations as runnable experiments
    dagger_variants  DAgger as main.py runs it: --resume and the ablations
    mixing           DAgger's beta-mixture env wrapper
    pool             several training seeds in a process pool
    results          the results-file format
    checkpoints      saved policies and DAgger data
    health           health checks of a finished run
    plots, pictures  figures and GIFs
"""
