-- A worker is alive: its leases run on, and its report is stored.
-- ARGV: prefix, worker, lease ms, report (JSON), lease...
local P, worker, lease_ms = ARGV[1], ARGV[2], tonumber(ARGV[3])
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
for i = 5, #ARGV do
  redis.call('ZADD', P .. 'inflight', 'XX', now + lease_ms, ARGV[i])
end
redis.call('HSET', P .. 'workers', worker, ARGV[4])
redis.call('ZADD', P .. 'beats', now, worker)
-- Reports of workers silent for a minute are dropped.
for _, w in ipairs(redis.call('ZRANGEBYSCORE', P .. 'beats', '-inf', now - 60000)) do
  redis.call('HDEL', P .. 'workers', w)
  redis.call('ZREM', P .. 'beats', w)
end
return 1
