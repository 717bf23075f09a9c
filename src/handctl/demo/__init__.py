"""The whole-hand demo (``handctl demo``): a simulated hand, the daemon, a user program.

``session`` starts and stops the two child processes; ``sequences`` is the user
program per profile; ``summary`` and ``plot`` report what happened.
"""
