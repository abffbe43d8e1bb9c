/**
 * Side products of a stream (StreamInfo.products): results a filter makes besides the points, such as the
 * change regions of filters.changeregions, which travel with the stream to the writers. The producer
 * announces one in `open` (a promise) and settles it in `run` before its last package; a writer awaits
 * every product after its last package and stores it with the points (writers.las beside the file,
 * writers.attributes in the layer folder), atomically with them.
 */
import type { SideProduct } from './types.ts';

/** A product and the functions that settle it. */
export function deferredProduct(name: string, extension: string, mediaType: string): { product: SideProduct; resolve(c: string | Uint8Array): void; reject(e: Error): void } {
  let resolve!: (c: string | Uint8Array) => void, reject!: (e: Error) => void;
  const content = new Promise<string | Uint8Array>((a, b) => { resolve = a; reject = b; });
  // A run that fails before any writer awaits it must not report an unhandled rejection.
  content.catch(() => undefined);
  return { product: { name, extension, mediaType, content }, resolve, reject };
}

/**
 * File names of products stored beside a file `base` (its path without extension): `<base><extension>`,
 * or `<base>.<name><extension>` for products that share an extension.
 */
export function productPaths(products: readonly SideProduct[], base: string): string[] {
  return products.map((p) => (products.filter((q) => q.extension === p.extension).length > 1 ? `${base}.${p.name}${p.extension}` : `${base}${p.extension}`));
}
