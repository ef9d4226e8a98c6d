"""Assessment: skill metrics of recorded or live episodes (`metrics`, from `episode`), FLS-style scores
against expert references (`scores`, `reference`), the learned scorer (`scorer`), the synthetic
trainees (`synthetic`), the instructor's report (`report`) and the trainee's scorecard (`scorecard`);
generic over what each task's spec declares (`roboscope_gym.tasks.spec`)."""
