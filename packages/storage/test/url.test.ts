import path from 'node:path';
import { describe, expect, it } from 'vitest';
import { LocalBlobStore, S3BlobStore, openBlobStore, parseStorageUrl } from '@vantage/storage';

describe('parseStorageUrl', () => {
  it('reads s3 URLs: bucket, prefix, endpoint, region (default us-east-1)', () => {
    expect(parseStorageUrl('s3://vantage?endpoint=http://127.0.0.1:8333')).toEqual({ kind: 's3', bucket: 'vantage', prefix: '', endpoint: 'http://127.0.0.1:8333', region: 'us-east-1' });
    expect(parseStorageUrl('s3://my.bucket-1/some/prefix/?endpoint=https://s3.example.org/&region=eu-west-3')).toEqual({
      kind: 's3',
      bucket: 'my.bucket-1',
      prefix: 'some/prefix',
      endpoint: 'https://s3.example.org',
      region: 'eu-west-3',
    });
    expect(parseStorageUrl('s3://vantage/p?endpoint=http%3A%2F%2F127.0.0.1%3A8333')).toMatchObject({ endpoint: 'http://127.0.0.1:8333' });
    expect(parseStorageUrl('s3://vantage')).toMatchObject({ endpoint: undefined });
  });

  it('reads folders: file:///abs and plain paths', () => {
    expect(parseStorageUrl('file:///srv/vantage/store')).toEqual({ kind: 'file', folder: '/srv/vantage/store' });
    expect(parseStorageUrl('/srv/store')).toEqual({ kind: 'file', folder: '/srv/store' });
    expect(parseStorageUrl('rel/store')).toEqual({ kind: 'file', folder: path.resolve('rel/store') });
  });

  it.each([
    ['', /empty/],
    ['s3://', /no bucket/],
    ['s3:///prefix', /no bucket/],
    ['s3://Upper?endpoint=http://x:1', /bucket name "Upper" is not valid/],
    ['s3://ab', /bucket name "ab" is not valid/],
    ['s3://key:secret@bucket', /credentials do not go in the URL/],
    ['s3://vantage?endpoint=http://k:s@127.0.0.1:8333', /credentials do not go in the endpoint/],
    ['s3://vantage?endpoint=127.0.0.1:8333', /endpoint "127\.0\.0\.1:8333" is not a URL \(e\.g\. http/],
    ['s3://vantage?endpoint=nonsense', /endpoint "nonsense" is not a URL/],
    ['s3://vantage?endpoint=ftp://h:1', /not http:\/\/ or https:\/\//],
    ['s3://vantage?endpoint=http://h:1/path', /has a path/],
    ['s3://vantage?endpont=http://h:1', /unknown parameter "endpont"/],
    ['s3://vantage?region=US EAST', /region "US EAST" is not valid/],
    ['s3://vantage/a/../b', /prefix/],
    ['s3://vantage/a//b', /prefix/],
    ['s3://vantage#frag', /fragment/],
    ['file://host/share', /"host" is a host/],
    ['file:///srv?x=1', /no query/],
    ['http://127.0.0.1:8333/bucket', /unsupported scheme "http:"/],
    ['gs://bucket', /unsupported scheme "gs:"/],
  ])('refuses %j with a clear error', (url, problem) => {
    expect(() => parseStorageUrl(url)).toThrow(problem);
    if (url) expect(() => parseStorageUrl(url)).toThrow(`storage URL "${url}"`);
  });
});

describe('openBlobStore', () => {
  it('opens the backend a URL names', async () => {
    const f = openBlobStore('file:///tmp/vantage-blob-open');
    expect(f).toBeInstanceOf(LocalBlobStore);
    expect(f.url).toBe('file:///tmp/vantage-blob-open');
    const s = openBlobStore('s3://vantage/cluster?endpoint=http://127.0.0.1:8333', { credentials: { accessKeyId: 'a', secretAccessKey: 'b' } });
    expect(s).toBeInstanceOf(S3BlobStore);
    expect(s.kind).toBe('s3');
    expect(s.url).toBe('s3://vantage/cluster?endpoint=http://127.0.0.1:8333&region=us-east-1');
    expect(s.url).not.toContain('a:b');
    await s.close();
  });
});
