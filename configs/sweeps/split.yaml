description: Good / bad split, exactly the top 50% (top_fraction, paper text) vs the top 50% rounded up plus every entry tied with the last good return (ties_good, our choice) vs the authors' heapq queue, exactly the top 50% with drawn bad entries tied with it relabelled good and their skip rule (exact_relabel, authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.split: [top_fraction, ties_good, exact_relabel]
