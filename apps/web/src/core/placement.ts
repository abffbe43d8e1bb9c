/**
 * Where a dataset sits in a workspace's frame: the rules live in @vantage/store/placement (framework-free, shared
 * with the server's panorama renderer); see there.
 */
export * from '@vantage/store/placement';
