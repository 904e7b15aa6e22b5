//! Evaluation suite: the paper's Table I reproduced in the simulated cell.
