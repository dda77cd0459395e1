"""Pure control laws (numpy in, numpy out): PF, MPF, CBF/CLF QPs, observers."""
