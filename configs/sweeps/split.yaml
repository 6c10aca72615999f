description: Good / bad split, the top 50% plus every entry tied with the last good return (paper text) vs exactly the top 50% with drawn bad entries tied with it relabelled good (authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.split: [ties_good, exact_relabel]
