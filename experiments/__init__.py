"""What runs the student files (above them in the layers; main.py calls it).

    jobs           what one `python main.py` command line does, and how it stops
    methods        the methods and ablations as runnable experiments (DAgger: dagger.run_dagger)
    ablations      DAgger's ablations, put where the student's code looks names up
    mixing         DAgger's beta-mixture env wrapper
    pool           several training seeds in a process pool
    results        the results-file format
    checkpoints    saved policies, and DAgger's Snapshot for --resume
    health         health checks of a finished run
    palette        every figure's colours, line styles and names
    results_plots  --plot's figures of the results files
    records_plots  --plot's figures of their records: the training loss, the survival curve
    replays        the saved policies played again: the GIF, the distribution-shift figures
"""
