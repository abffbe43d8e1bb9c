/** ISPRS filter-test confusion counts (Sithole & Vosselman 2004), ground = class 2, anything else = object. */
export interface FilterConfusion {
  /** ground → ground */ a: number;
  /** ground → object (Type I) */ b: number;
  /** object → ground (Type II) */ c: number;
  /** object → object */ d: number;
}

export interface FilterMetrics extends FilterConfusion {
  n: number;
  /** b / (a + b) */ typeI: number;
  /** c / (c + d) */ typeII: number;
  /** (b + c) / n */ total: number;
  /** Cohen's kappa: (po − pe) / (1 − pe), po = (a+d)/n, pe = ((a+b)(a+c) + (c+d)(b+d)) / n². */
  kappa: number;
}

const GROUND = 2;

/** Confusion counts of a filter's classes against the reference classes, point by point. */
export function filterConfusion(reference: Uint8Array, predicted: Uint8Array): FilterConfusion {
  if (reference.length !== predicted.length) throw new RangeError(`reference has ${reference.length} points, prediction ${predicted.length}`);
  let a = 0, b = 0, c = 0, d = 0;
  for (let i = 0; i < reference.length; i++) {
    const refGround = reference[i] === GROUND, predGround = predicted[i] === GROUND;
    if (refGround) predGround ? a++ : b++;
    else predGround ? c++ : d++;
  }
  return { a, b, c, d };
}

/** The ISPRS metrics as fractions (multiply by 100 for the published percentages); NaN where undefined. */
export function filterMetrics(reference: Uint8Array, predicted: Uint8Array): FilterMetrics {
  const { a, b, c, d } = filterConfusion(reference, predicted);
  const n = a + b + c + d;
  const po = (a + d) / n;
  const pe = ((a + b) * (a + c) + (c + d) * (b + d)) / (n * n);
  return { a, b, c, d, n, typeI: b / (a + b), typeII: c / (c + d), total: (b + c) / n, kappa: (po - pe) / (1 - pe) };
}
