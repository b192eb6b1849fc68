"""The grader's sandboxed side, which runs in the student process: it runs a student's
function and returns plain data.

The autograder's tests (tests/test_bc.py, test_flow.py, test_dagger.py) never import a
student file. They hand a task to a process of its own, the *student process*
(grader/trusted/sandbox.py starts it, as an unprivileged user on Gradescope), which calls the
student's function on given inputs, with spy policies, spy envs and stand-ins put where
the study guide's code looks them up (`dagger.FlappyBirdEnv`, `dagger.DeterministicExpert`,
`bc.bc_loss`). What comes back is arrays: states, labels, executed actions, losses,
gradients. The tests decide from those alone, replaying the env and recomputing every
answer themselves, so nothing said here is believed unless the test can check it.

    spies    the spy policies, envs and models, whose observations show in what they do
    fake_gpu a stand-in GPU for the device checks: a device of its own, its values on the CPU
    tasks    the tasks: one student function each, run with spies, answered as arrays
    server   the fork server (Linux) and the one-task runner (elsewhere)

It holds no solution of any problem. What it agrees on with the trusted side (the limits
it runs under, its READY) is grader/protocol.py, standard library only.
"""
