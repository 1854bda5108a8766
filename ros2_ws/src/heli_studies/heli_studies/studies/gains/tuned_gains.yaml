# Gains tuned by study 'tune' (seed 11): training cost 0.0241386 (nominal 0.0391803) over 32 runs;
# held-out validation cost 0.0236163 (nominal 0.0396207) over 100 runs.
# Load with: ./heli offline --gains tuned_gains.yaml  (or ./heli run --gains ...)
controller:
  k: [3.4272853108789847, 2.423490692057109, 5.496870497694186]
  beta: [1.4515362894201633, 1.562802130982004, 5.386160330097919]
  alpha: [1.2997343066361149, 1.7991323202559235, 1.2457117750540556]
