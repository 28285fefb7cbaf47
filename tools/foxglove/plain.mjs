// Decoded ROS messages as plain JSON: typed arrays as arrays, 64-bit integers as numbers where
// exact (else strings), arrays longer than maxArray shortened to their length and first items.
export function plain(value, maxArray = 64) {
  if (typeof value === 'bigint') {
    return Number.isSafeInteger(Number(value)) ? Number(value) : value.toString();
  }
  if (ArrayBuffer.isView(value) || Array.isArray(value)) {
    const items = Array.from(value);
    if (items.length > maxArray) {
      return { length: items.length, first: items.slice(0, 8).map((v) => plain(v, maxArray)) };
    }
    return items.map((v) => plain(v, maxArray));
  }
  if (value && typeof value === 'object') {
    const obj = {};
    for (const [k, v] of Object.entries(value)) obj[k] = plain(v, maxArray);
    return obj;
  }
  return value;
}
