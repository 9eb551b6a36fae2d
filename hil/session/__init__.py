"""A session as processes: the public driver, process supervision, the lockstep clock, clock offsets."""
