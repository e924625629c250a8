// Colour scales for grasp quality, t in [0, 1] (0 weakest, 1 most robust), as [r, g, b] in
// [0, 1]. `green-red` is the DNaaS look; the other two are safe for red-green colour blindness.

const STOPS = {
  'green-red': [
    [0.0, [0.86, 0.1, 0.1]],
    [0.5, [0.95, 0.8, 0.12]],
    [1.0, [0.1, 0.8, 0.22]],
  ],
  // matplotlib viridis, sampled at 9 points.
  viridis: [
    [0.0, [0.267, 0.005, 0.329]],
    [0.125, [0.283, 0.141, 0.458]],
    [0.25, [0.254, 0.265, 0.53]],
    [0.375, [0.207, 0.372, 0.553]],
    [0.5, [0.164, 0.471, 0.558]],
    [0.625, [0.128, 0.567, 0.551]],
    [0.75, [0.135, 0.659, 0.518]],
    [0.875, [0.478, 0.821, 0.318]],
    [1.0, [0.993, 0.906, 0.144]],
  ],
  // Diverging blue (weak) to orange (robust), after ColorBrewer PuOr.
  'blue-orange': [
    [0.0, [0.13, 0.4, 0.85]],
    [0.5, [0.85, 0.85, 0.85]],
    [1.0, [0.95, 0.52, 0.05]],
  ],
};

export const PALETTES = Object.keys(STOPS);

/** Colour of `t` in `palette` (clamped). */
export function colour(palette, t) {
  const stops = STOPS[palette] ?? STOPS['green-red'];
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  for (let i = 1; i < stops.length; i++) {
    const [t1, c1] = stops[i];
    if (x <= t1) {
      const [t0, c0] = stops[i - 1];
      const u = (x - t0) / (t1 - t0);
      return [0, 1, 2].map((k) => c0[k] + u * (c1[k] - c0[k]));
    }
  }
  return stops[stops.length - 1][1];
}

/** CSS `rgb(...)` of `colour(palette, t)`. */
export function css(palette, t) {
  const [r, g, b] = colour(palette, t).map((c) => Math.round(c * 255));
  return `rgb(${r}, ${g}, ${b})`;
}

/** A CSS linear-gradient for the legend. */
export function gradient(palette) {
  const stops = [];
  for (let i = 0; i <= 10; i++) stops.push(`${css(palette, i / 10)} ${i * 10}%`);
  return `linear-gradient(to right, ${stops.join(', ')})`;
}
