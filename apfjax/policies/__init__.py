"""Trained policies after training: the actors file of a run (``actors``), greedy
episodes in the MJX env (``rollout``), videos (``render``) and the numpy-only export
for a robot (``export``)."""
