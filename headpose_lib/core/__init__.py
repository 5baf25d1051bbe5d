"""The bottom of the pipeline: shared facts (rates, axes, the paper's tables), paths, seeds, errors, atomic writes."""
