"""Provided code: the machinery around the three problems. Nothing here is a blank.

Read it if you like; you edit only bc.py, flow.py and dagger.py (and their tests tell
you what is wrong). Each module has one job:

    chunks       the chunk length, EXECUTE_STEPS and windowing (numpy only)
    policy       the ChunkPolicy interface every policy offers
    training     the minibatch loop shared by BC and flow matching
    evaluation   the vectorised, receding-horizon evaluator
    seeds        seed_everything and the disjoint env seed ranges
    settings     the methods, the ablations and their defaults (no torch: --help is fast)
    methods      the methods and ablations as runnable experiments
    dagger_runs  DAgger as main.py runs it: checkpoints, --resume and the ablations
    mixing       DAgger's beta-mixture env wrapper
    experiments  several training seeds in a process pool
    results      the results-file format
    checkpoints  saved policies and DAgger data
    files        atomic writes that Ctrl-C cannot tear
    plots, pictures   figures and GIFs
    patching     one way to put stand-ins where student code looks names up
    grading/     the autograder's student side: runs your function, returns its data
"""
