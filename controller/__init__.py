"""quadlink controller side: the paper's hybrid laws, references, allocation and metrics."""
